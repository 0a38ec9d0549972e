"""The runtime every q2p node shares (docs/architecture.md), beside the contract (q2p_msgs_py).

- node_utils: the node skeleton (parameters declared with descriptors, episodes, steady timers,
  service calls, `run_node`: signals, exit requests, the final status, shutdown)
- lockstep: following the lock-step clock as plain state machines (no ROS import)
- ros_env: the environment of every q2p process (localhost discovery, a ROS_DOMAIN_ID per run,
  the Fast DDS profile)
"""
