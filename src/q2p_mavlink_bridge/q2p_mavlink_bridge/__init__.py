"""PX4 offboard over MAVLink (pymavlink) and a PX4-like vehicle for rehearsal and tests."""
