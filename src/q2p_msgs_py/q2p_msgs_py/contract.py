"""The topic contract (docs/architecture.md) in one place: names, types, QoS, joint names, frame ids.

No node spells a topic name or a joint name; they import them from here. Message classes are
imported lazily by `Topic.msg_type` so this module loads without ROS (the launcher's report code and
plain-pytest cores use the names too).
"""

from __future__ import annotations

import importlib
from dataclasses import dataclass

# --- frames (REP-103/105) --------------------------------------------------------------------
WORLD_FRAME = "map"  # ENU, the mimicry frame shared by target and platform
PLATFORM_BODY_FRAME = "base_link"  # FLU body of the multirotor
# child_frame_id of platform odometry while the platform does not fly the controller's commands:
# quad_sim holding it before the first command reaches it (real time), the MAVLink bridge before
# OFFBOARD is engaged or in its hover failsafe. The MPC's disturbance estimator learns nothing from
# it (fed to it, such motion read as a disturbance of 3-5 m/s^2 and 20 rad/s^2).
PLATFORM_HELD_FRAME = "base_link_held"
TARGET_BODY_FRAME = "x8/base_link"  # FLU body of the X8 target (its own id, so TF never mixes them)

# --- joint names -----------------------------------------------------------------------------
# Fixed-wing controls u_fw = [ail, elev, tla, rud], normalized to the bounds below: the ranges of
# /q2p/policy/command, which the target model clips to and validates against (jsbsim_fdm).
X8_CONTROL_JOINTS = ("aileron", "elevator", "throttle", "rudder")
X8_CONTROL_LOWER = (-1.0, -1.0, 0.0, -1.0)
X8_CONTROL_UPPER = (1.0, 1.0, 1.0, 1.0)
# Multirotor motors u_mr = [T0..T3] as fractions of T_max in [0, 1]. Order and geometry follow PX4's
# quad X: motor_0 front right (CCW), motor_1 rear left (CCW), motor_2 front left (CW),
# motor_3 rear right (CW), seen from above.
MOTOR_JOINTS = ("motor_0", "motor_1", "motor_2", "motor_3")
MOTOR_LOWER = 0.0
MOTOR_UPPER = 1.0
# The single "joint" of a state trajectory: the body whose states it carries.
TARGET_STATE_JOINT = TARGET_BODY_FRAME
PLATFORM_STATE_JOINT = PLATFORM_BODY_FRAME


# --- QoS -------------------------------------------------------------------------------------
@dataclass(frozen=True)
class QosSpec:
    """A QoS profile as plain data; `to_ros()` builds the rclpy profile."""

    depth: int = 10
    reliable: bool = True
    transient_local: bool = False

    def to_ros(self):
        from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

        return QoSProfile(
            history=HistoryPolicy.KEEP_LAST,
            depth=self.depth,
            reliability=ReliabilityPolicy.RELIABLE if self.reliable else ReliabilityPolicy.BEST_EFFORT,
            durability=(
                DurabilityPolicy.TRANSIENT_LOCAL if self.transient_local else DurabilityPolicy.VOLATILE
            ),
        )


# Streams the loop runs on are reliable: in lock-step a lost message would stall a step, and in
# real time the rates are low enough (<= 200 Hz) that reliability costs nothing measurable.
STREAM_QOS = QosSpec(depth=10, reliable=True)
# Status is latched so a late subscriber (a test, the launcher) sees the last one. Its status's
# hardware_id is the publishing node's fully qualified name (/q2p/scenario/status has two possible
# publishers: the scenario player and the policy node in its slot).
STATUS_QOS = QosSpec(depth=5, reliable=True, transient_local=True)
# rclpy's own time source subscribes best-effort depth 1; a reliable publisher matches it.
CLOCK_QOS = QosSpec(depth=10, reliable=True)


@dataclass(frozen=True)
class Topic:
    name: str
    type_name: str  # "package/msg/Type", as rosbag2 and Foxglove spell it
    qos: QosSpec = STREAM_QOS
    description: str = ""

    @property
    def msg_type(self):
        pkg, _, cls = self.type_name.split("/")
        return getattr(importlib.import_module(f"{pkg}.msg"), cls)


POLICY_COMMAND = Topic(
    "/q2p/policy/command",
    "trajectory_msgs/msg/JointTrajectory",
    description="X8 controls over the horizon (aileron, elevator, throttle, rudder), normalized",
)
TARGET_ODOM = Topic(
    "/q2p/target/odom", "nav_msgs/msg/Odometry", description="where the X8 is now (map ENU, body FLU)"
)
TARGET_REFERENCE = Topic(
    "/q2p/target/reference",
    "trajectory_msgs/msg/MultiDOFJointTrajectory",
    description="predicted X8 states from t to t+T at the MPC's node spacing",
)
TARGET_APPLIED_COMMAND = Topic(
    "/q2p/target/applied_command",
    "trajectory_msgs/msg/JointTrajectory",
    description="the X8 command as flown (the shield's change of the policy's), with each reference; shield on only",
)
TARGET_STATUS = Topic("/q2p/target/status", "diagnostic_msgs/msg/DiagnosticArray", STATUS_QOS)
MOTOR_COMMAND = Topic(
    "/q2p/platform/motor_command",
    "trajectory_msgs/msg/JointTrajectory",
    description="motor_0..motor_3 thrust fractions in [0,1]: points[0] now, the rest the plan",
)
PLATFORM_ODOM = Topic(
    "/q2p/platform/odom", "nav_msgs/msg/Odometry", description="where the platform is now"
)
PLATFORM_STATUS = Topic("/q2p/platform/status", "diagnostic_msgs/msg/DiagnosticArray", STATUS_QOS)
MPC_PLAN = Topic(
    "/q2p/mpc/plan",
    "trajectory_msgs/msg/MultiDOFJointTrajectory",
    description="predicted platform states over the horizon, body rates included",
)
MPC_STATUS = Topic("/q2p/mpc/status", "diagnostic_msgs/msg/DiagnosticArray", STATUS_QOS)
BRIDGE_STATUS = Topic("/q2p/bridge/status", "diagnostic_msgs/msg/DiagnosticArray", STATUS_QOS)
SCENARIO_STATUS = Topic("/q2p/scenario/status", "diagnostic_msgs/msg/DiagnosticArray", STATUS_QOS)
CLOCK = Topic("/clock", "rosgraph_msgs/msg/Clock", CLOCK_QOS, "sim time from the one clock owner")

ALL_TOPICS = (
    POLICY_COMMAND,
    TARGET_ODOM,
    TARGET_REFERENCE,
    TARGET_APPLIED_COMMAND,
    TARGET_STATUS,
    MOTOR_COMMAND,
    PLATFORM_ODOM,
    PLATFORM_STATUS,
    MPC_PLAN,
    MPC_STATUS,
    BRIDGE_STATUS,
    SCENARIO_STATUS,
    CLOCK,
)
TOPICS_BY_NAME = {t.name: t for t in ALL_TOPICS}
