"""q2p_target_model.geodesy: WGS84 geodetic <-> ECEF <-> local NED, against known points."""

import numpy as np
import pytest
from q2p_target_model.geodesy import (
    WGS84_A_M,
    WGS84_B_M,
    GeodeticOrigin,
    LocalNed,
    ecef_to_geodetic,
    geodetic_to_ecef,
)


@pytest.mark.parametrize(
    "lat_deg, lon_deg, h_m, ecef_m",
    [
        (0.0, 0.0, 0.0, (WGS84_A_M, 0.0, 0.0)),
        (0.0, 90.0, 100.0, (0.0, WGS84_A_M + 100.0, 0.0)),
        (90.0, 0.0, 0.0, (0.0, 0.0, WGS84_B_M)),
        (-90.0, 0.0, 10.0, (0.0, 0.0, -WGS84_B_M - 10.0)),
    ],
)
def test_known_points_in_ecef_and_back(lat_deg, lon_deg, h_m, ecef_m):
    p = geodetic_to_ecef(np.radians(lat_deg), np.radians(lon_deg), h_m)
    np.testing.assert_allclose(p, ecef_m, rtol=0, atol=1e-8)
    lat, lon, h = ecef_to_geodetic(p)
    assert lat == pytest.approx(np.radians(lat_deg), abs=1e-12) and h == pytest.approx(h_m, abs=1e-6)
    if abs(lat_deg) < 90.0:
        assert lon == pytest.approx(np.radians(lon_deg), abs=1e-12)


def test_height_is_along_the_ellipsoid_normal_from_a_point_on_it():
    """At h = 0 the point is on the ellipsoid; a height h moves it h metres along the normal
    (cos lat cos lon, cos lat sin lon, sin lat)."""
    rng = np.random.default_rng(1)
    for lat, lon in zip(rng.uniform(-1.5, 1.5, 50), rng.uniform(-np.pi, np.pi, 50), strict=True):
        on = geodetic_to_ecef(lat, lon, 0.0)
        assert (on[0] ** 2 + on[1] ** 2) / WGS84_A_M**2 + on[2] ** 2 / WGS84_B_M**2 == pytest.approx(1.0, abs=1e-14)
        normal = np.array([np.cos(lat) * np.cos(lon), np.cos(lat) * np.sin(lon), np.sin(lat)])
        np.testing.assert_allclose(geodetic_to_ecef(lat, lon, 1234.5) - on, 1234.5 * normal, rtol=0, atol=1e-6)
        back_lat, back_lon, back_h = ecef_to_geodetic(geodetic_to_ecef(lat, lon, 1234.5))
        np.testing.assert_allclose((back_lat, back_lon), (lat, lon), rtol=0, atol=1e-9)
        assert back_h == pytest.approx(1234.5, abs=1e-4)  # its documented sub-millimetre


def test_local_ned_axes_point_north_east_and_down():
    """A small step in latitude is north, in longitude east, in height up, at the origin's
    distances along the meridian and the parallel."""
    origin = GeodeticOrigin(lat_deg=47.4, lon_deg=8.5, alt_m=400.0)
    frame = LocalNed(origin)
    lat0, lon0 = np.radians(47.4), np.radians(8.5)
    e2 = 1.0 - (WGS84_B_M / WGS84_A_M) ** 2
    sin2 = np.sin(lat0) ** 2
    meridian_m = WGS84_A_M * (1.0 - e2) / (1.0 - e2 * sin2) ** 1.5  # radius of curvature along the meridian
    prime_m = WGS84_A_M / np.sqrt(1.0 - e2 * sin2)
    d = 1e-6  # rad: ~6 m, where the curvature's second-order terms are below 1e-5 m
    np.testing.assert_allclose(frame.ned_from_geodetic(lat0 + d, lon0, 400.0), [(meridian_m + 400.0) * d, 0, 0], atol=1e-5)
    np.testing.assert_allclose(frame.ned_from_geodetic(lat0, lon0 + d, 400.0), [0, (prime_m + 400.0) * np.cos(lat0) * d, 0], atol=1e-5)
    np.testing.assert_allclose(frame.ned_from_geodetic(lat0, lon0, 450.0), [0, 0, -50.0], atol=1e-8)
    np.testing.assert_allclose(frame.geodetic_from_ned([0.0, 0.0, -50.0]), (lat0, lon0, 450.0), atol=1e-6)
    np.testing.assert_allclose(frame.r_ned0_from_local(lat0, lon0), np.eye(3), atol=1e-15)
