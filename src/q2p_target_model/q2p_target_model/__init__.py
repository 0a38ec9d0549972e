"""The Skywalker X8 target: JSBSim model, trim, predictor, target_model node, scenario player, flight-log replay."""
