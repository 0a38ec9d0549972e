"""PX4's custom flight modes as they travel in HEARTBEAT.custom_mode and MAV_CMD_DO_SET_MODE.

The mode numbers, the name -> (main, sub) table and the names are pymavlink's (mavutil
PX4_CUSTOM_*, px4_map, interpret_px4_mode: what MAVProxy shows); only the failsafe choices the
bridge offers and the packing of custom_mode are ours. PX4 packs custom_mode as a little-endian
union {uint16 reserved; uint8 main_mode; uint8 sub_mode}, so main = bits 16..23 and sub = bits
24..31 (px4_custom_mode.h); mavutil decodes it only inside interpret_px4_mode.
"""

from __future__ import annotations

# isort: off
from . import mavlink_io  # noqa: F401  (sets MAVLINK20 before mavutil picks its dialect at import)
from pymavlink import mavutil
# isort: on

# The numbers the bridge and the PX4-like vehicle name in code (the rest: mavutil.PX4_CUSTOM_*).
MAIN_POSCTL = mavutil.PX4_CUSTOM_MAIN_MODE_POSCTL
MAIN_AUTO = mavutil.PX4_CUSTOM_MAIN_MODE_AUTO
MAIN_OFFBOARD = mavutil.PX4_CUSTOM_MAIN_MODE_OFFBOARD
SUB_AUTO_LOITER = mavutil.PX4_CUSTOM_SUB_MODE_AUTO_LOITER
SUB_AUTO_LAND = mavutil.PX4_CUSTOM_SUB_MODE_AUTO_LAND


def _main_sub(px4_map_name: str) -> tuple[int, int]:
    _base_mode, main, sub = mavutil.px4_map[px4_map_name]
    return main, sub


# The failsafe modes the bridge may request, by their parameter name: (main, sub).
FAILSAFE_MODES = {
    "hold": _main_sub("LOITER"),
    "position": _main_sub("POSCTL"),
    "land": _main_sub("LAND"),
}


def encode_custom_mode(main: int, sub: int = 0) -> int:
    return (int(main) & 0xFF) << 16 | (int(sub) & 0xFF) << 24


def decode_custom_mode(custom_mode: int) -> tuple[int, int]:
    custom_mode = int(custom_mode)
    return (custom_mode >> 16) & 0xFF, (custom_mode >> 24) & 0xFF


def mode_name(main: int, sub: int = 0) -> str:
    """pymavlink's name of a PX4 mode (POSCTL, OFFBOARD, LOITER, LAND, ...); one it does not
    know keeps its numbers, so a log still says which it was."""
    name = mavutil.interpret_px4_mode(0, encode_custom_mode(main, sub))
    return f"UNKNOWN(main{main}.sub{sub})" if name == "UNKNOWN" else name
