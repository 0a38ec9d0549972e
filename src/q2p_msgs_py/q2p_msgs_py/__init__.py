"""The q2p interface contract (docs/architecture.md): topic names, message types, QoS, joint names, frame ids,
and the conversions between messages and the cores' numeric NED/FRD vectors.

- contract: names, types, QoS (no ROS import until a message class is asked for)
- frames: NED/FRD <-> ENU/FLU, Euler, quaternions, rotation matrices (numpy only)
- validation: MessageRejected (names the field) and RejectionCounter (no ROS import)
- convert: Odometry / JointTrajectory / MultiDOFJointTrajectory / DiagnosticArray <-> arrays
- status: the typed status of each node's status topic (what other programs read of it)
- ros_env: localhost discovery and a ROS_DOMAIN_ID per run
- node_utils: small shared rclpy helpers (parameter declaration with descriptors, entry points)
"""
