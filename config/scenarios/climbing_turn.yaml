# A 60 s X8 climbing turn: the manoeuvre type of the paper's real-flight comparison (a climbing
# turn around Volcan de Fuego), flown by the JSBSim X8 from a turn trim.
q2p_launch:
  ros__parameters:
    duration_s: 60.0
    description: "60 s X8 climbing turn from a turn trim"

scenario_player:
  ros__parameters:
    scenario: climbing_turn
