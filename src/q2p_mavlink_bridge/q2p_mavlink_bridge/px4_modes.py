"""PX4's custom flight modes as they travel in HEARTBEAT.custom_mode and MAV_CMD_DO_SET_MODE.

PX4 packs custom_mode as a little-endian union {uint16 reserved; uint8 main_mode; uint8 sub_mode},
so main = bits 16..23 and sub = bits 24..31 (px4_custom_mode.h).
"""

from __future__ import annotations

MAIN_MANUAL = 1
MAIN_ALTCTL = 2
MAIN_POSCTL = 3
MAIN_AUTO = 4
MAIN_ACRO = 5
MAIN_OFFBOARD = 6
MAIN_STABILIZED = 7

SUB_AUTO_READY = 1
SUB_AUTO_TAKEOFF = 2
SUB_AUTO_LOITER = 3
SUB_AUTO_MISSION = 4
SUB_AUTO_RTL = 5
SUB_AUTO_LAND = 6

# The failsafe modes the bridge may request, by their parameter name: (main, sub).
FAILSAFE_MODES = {
    "hold": (MAIN_AUTO, SUB_AUTO_LOITER),
    "position": (MAIN_POSCTL, 0),
    "land": (MAIN_AUTO, SUB_AUTO_LAND),
}

_NAMES = {
    (MAIN_MANUAL, 0): "MANUAL",
    (MAIN_ALTCTL, 0): "ALTCTL",
    (MAIN_POSCTL, 0): "POSCTL",
    (MAIN_ACRO, 0): "ACRO",
    (MAIN_OFFBOARD, 0): "OFFBOARD",
    (MAIN_STABILIZED, 0): "STABILIZED",
    (MAIN_AUTO, SUB_AUTO_READY): "AUTO.READY",
    (MAIN_AUTO, SUB_AUTO_TAKEOFF): "AUTO.TAKEOFF",
    (MAIN_AUTO, SUB_AUTO_LOITER): "AUTO.LOITER",
    (MAIN_AUTO, SUB_AUTO_MISSION): "AUTO.MISSION",
    (MAIN_AUTO, SUB_AUTO_RTL): "AUTO.RTL",
    (MAIN_AUTO, SUB_AUTO_LAND): "AUTO.LAND",
}


def encode_custom_mode(main: int, sub: int = 0) -> int:
    return (int(main) & 0xFF) << 16 | (int(sub) & 0xFF) << 24


def decode_custom_mode(custom_mode: int) -> tuple[int, int]:
    custom_mode = int(custom_mode)
    return (custom_mode >> 16) & 0xFF, (custom_mode >> 24) & 0xFF


def mode_name(main: int, sub: int = 0) -> str:
    return _NAMES.get((main, sub if main == MAIN_AUTO else 0), f"main{main}.sub{sub}")
