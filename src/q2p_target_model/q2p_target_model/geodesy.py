"""WGS84 geodetic <-> ECEF <-> a local NED frame fixed at an origin (numpy only, no ROS).

JSBSim flies on the WGS84 ellipsoid (geodetic latitude, longitude, height above the ellipsoid);
the cores work in a flat local NED frame whose origin is a fixed geodetic point. The map is exact
(no flat-earth approximation): position via ECEF, attitude via the ECEF->NED rotation at the origin.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

WGS84_A_M = 6378137.0
WGS84_F = 1.0 / 298.257223563
WGS84_E2 = WGS84_F * (2.0 - WGS84_F)
WGS84_B_M = WGS84_A_M * (1.0 - WGS84_F)


def geodetic_to_ecef(lat_rad: float, lon_rad: float, h_m: float) -> np.ndarray:
    sin_lat, cos_lat = np.sin(lat_rad), np.cos(lat_rad)
    n_m = WGS84_A_M / np.sqrt(1.0 - WGS84_E2 * sin_lat * sin_lat)
    return np.array(
        [
            (n_m + h_m) * cos_lat * np.cos(lon_rad),
            (n_m + h_m) * cos_lat * np.sin(lon_rad),
            (n_m * (1.0 - WGS84_E2) + h_m) * sin_lat,
        ]
    )


def ecef_to_geodetic(p_ecef_m) -> tuple[float, float, float]:
    """(lat_rad, lon_rad, h_m). Bowring's start and three Newton-like refinements: sub-mm anywhere
    within the atmosphere."""
    x, y, z = (float(v) for v in p_ecef_m)
    lon = np.arctan2(y, x)
    rho = np.hypot(x, y)
    lat = np.arctan2(z, rho * (1.0 - WGS84_E2))
    h = 0.0
    for _ in range(4):
        sin_lat = np.sin(lat)
        n_m = WGS84_A_M / np.sqrt(1.0 - WGS84_E2 * sin_lat * sin_lat)
        h = rho / np.cos(lat) - n_m if abs(lat) < 1.4 else z / sin_lat - n_m * (1.0 - WGS84_E2)
        lat = np.arctan2(z, rho * (1.0 - WGS84_E2 * n_m / (n_m + h)))
    return float(lat), float(lon), float(h)


def rotation_ned_from_ecef(lat_rad: float, lon_rad: float) -> np.ndarray:
    """R (3, 3) taking ECEF coordinates to the local NED coordinates at (lat, lon)."""
    sl, cl = np.sin(lat_rad), np.cos(lat_rad)
    so, co = np.sin(lon_rad), np.cos(lon_rad)
    return np.array(
        [
            [-sl * co, -sl * so, cl],
            [-so, co, 0.0],
            [-cl * co, -cl * so, -sl],
        ]
    )


@dataclass(frozen=True)
class GeodeticOrigin:
    """The point where local NED is (0, 0, 0): geodetic latitude/longitude in degrees, height above
    the WGS84 ellipsoid (JSBSim's sea level) in metres."""

    lat_deg: float = 0.0
    lon_deg: float = 0.0
    alt_m: float = 0.0


class LocalNed:
    """Local NED frame at a GeodeticOrigin."""

    def __init__(self, origin: GeodeticOrigin = GeodeticOrigin()):
        self.origin = origin
        self._lat0 = np.radians(origin.lat_deg)
        self._lon0 = np.radians(origin.lon_deg)
        self.p0_ecef_m = geodetic_to_ecef(self._lat0, self._lon0, origin.alt_m)
        self.r_ned0_from_ecef = rotation_ned_from_ecef(self._lat0, self._lon0)

    def ned_from_geodetic(self, lat_rad: float, lon_rad: float, h_m: float) -> np.ndarray:
        return self.r_ned0_from_ecef @ (geodetic_to_ecef(lat_rad, lon_rad, h_m) - self.p0_ecef_m)

    def geodetic_from_ned(self, p_ned_m) -> tuple[float, float, float]:
        return ecef_to_geodetic(self.p0_ecef_m + self.r_ned0_from_ecef.T @ np.asarray(p_ned_m, float))

    def r_ned0_from_local(self, lat_rad: float, lon_rad: float) -> np.ndarray:
        """Rotation from the local NED at (lat, lon) to the origin's NED (identity at the origin)."""
        return self.r_ned0_from_ecef @ rotation_ned_from_ecef(lat_rad, lon_rad).T
