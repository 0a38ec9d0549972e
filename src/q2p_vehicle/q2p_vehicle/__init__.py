"""The multi-rotor's model, one home for the controller and the simulator (no ROS import)."""
