"""The q2p interface contract (docs/architecture.md): topic names, message types, QoS, joint names, frame ids,
and the conversions between messages and the cores' numeric NED/FRD vectors.

- contract: names, types, QoS (no ROS import until a message class is asked for)
- frames: NED/FRD <-> ENU/FLU, Euler, quaternions, rotation matrices (numpy only)
- validation: MessageRejected (names the field) and RejectionCounter (no ROS import)
- convert: Odometry / JointTrajectory / MultiDOFJointTrajectory / DiagnosticArray <-> arrays
- cdr, wire: the hot messages as bytes, the states' wire form (its C helper: native_helpers)
- params: ROS-free parameter descriptions, part of each node's interface
- status: the typed status of each node's status topic (what other programs read of it)
"""
