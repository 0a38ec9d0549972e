"""The JSBSim X8 equals the published model (Gryte et al. 2018): table read-back, forces against an
independent implementation of forces.m, inertia, propeller, actuators, trim."""

from __future__ import annotations

import numpy as np
import pytest
from q2p_target_model.jsbsim_fdm import FullState, X8Fdm
from q2p_target_model.x8 import X8

SLUG_FT2_TO_KG_M2 = 14.5939029 * 0.3048**2
LBF_TO_N = 4.4482216
KG_M3_PER_SLUG_FT3 = 515.378818

# The table of x8-skywalker-model.md, written out again here (not read from the model).
TABLE = {
    "C_L_0": 0.0867356, "C_L_alpha": 4.020328, "C_L_q": 3.87, "C_L_delta_e": 0.2780736,
    "C_D_0": 0.0197, "C_D_alpha1": 0.0790915, "C_D_alpha2": 1.05547, "C_D_beta1": -0.005843,
    "C_D_beta2": 0.1478119, "C_D_q": 0.0, "C_D_delta_e": 0.0633474,
    "C_m_0": 0.02275, "C_m_alpha": -0.4629, "C_m_q": -1.301237, "C_m_delta_e": -0.2292,
    "C_Y_0": 0.0, "C_Y_beta": -0.2238722, "C_Y_p": -0.1373551, "C_Y_r": 0.0838688, "C_Y_delta_a": 0.0432764,
    "C_l_0": 0.0, "C_l_beta": -0.0848963, "C_l_p": -0.404198, "C_l_r": 0.0555206, "C_l_delta_a": 0.1201881,
    "C_n_0": 0.0, "C_n_beta": 0.0283, "C_n_p": 0.0043655, "C_n_r": -0.072, "C_n_delta_a": -0.00339,
}
S, B, C, S_PROP, K_MOTOR, MASS = 0.75, 2.1, 0.357143, 0.1017876, 40.0, 3.364
J_FRD = np.array([[1.229, 0.0, -0.9343], [0.0, 0.1702, 0.0], [-0.9343, 0.0, 0.8808]])


def reference_coefficients(alpha, beta, va, p, q, r, de, da):
    """forces.m's dimensionless coefficients."""
    t = TABLE
    qn, pn, rn = q * C / (2 * va), p * B / (2 * va), r * B / (2 * va)
    return {
        "C_L": t["C_L_0"] + t["C_L_alpha"] * alpha + t["C_L_q"] * qn + t["C_L_delta_e"] * de,
        "C_D": t["C_D_0"] + t["C_D_alpha1"] * alpha + t["C_D_alpha2"] * alpha**2 + t["C_D_beta1"] * beta
        + t["C_D_beta2"] * beta**2 + t["C_D_q"] * qn + t["C_D_delta_e"] * de**2,
        "C_m": t["C_m_0"] + t["C_m_alpha"] * alpha + t["C_m_q"] * qn + t["C_m_delta_e"] * de,
        "C_Y": t["C_Y_beta"] * beta + t["C_Y_p"] * pn + t["C_Y_r"] * rn + t["C_Y_delta_a"] * da,
        "C_l": t["C_l_beta"] * beta + t["C_l_p"] * pn + t["C_l_r"] * rn + t["C_l_delta_a"] * da,
        "C_n": t["C_n_beta"] * beta + t["C_n_p"] * pn + t["C_n_r"] * rn + t["C_n_delta_a"] * da,
    }


def wind_to_body(alpha, beta):
    """Wind -> body FRD rotation, wind x along the relative velocity: Rzyx(0, alpha, -beta)^T.

    forces.m writes Rzyx(0, alpha, beta)^T, which points the drag's side component the wrong way
    when beta != 0 (its first column has -sin(beta) where the relative velocity has +sin(beta)).
    The model uses JSBSim's standard wind axes, i.e. this matrix; at beta = 0 both are the same, so
    trim and every longitudinal figure are unaffected."""
    ry = np.array([[np.cos(alpha), 0, np.sin(alpha)], [0, 1, 0], [-np.sin(alpha), 0, np.cos(alpha)]])
    rz = np.array([[np.cos(-beta), -np.sin(-beta), 0], [np.sin(-beta), np.cos(-beta), 0], [0, 0, 1]])
    return (rz @ ry).T


def reference_forces_moments(rho, alpha, beta, va, p, q, r, de, da, tla):
    """Body FRD aerodynamic + propeller force (N) and moment (N m), as forces.m computes them
    (with the wind axes of `wind_to_body`)."""
    c = reference_coefficients(alpha, beta, va, p, q, r, de, da)
    qbar = 0.5 * rho * va**2
    lift, drag, side = qbar * S * c["C_L"], qbar * S * c["C_D"], qbar * S * c["C_Y"]
    f_aero = wind_to_body(alpha, beta) @ np.array([-drag, side, -lift])
    m_aero = qbar * S * np.array([B * c["C_l"], C * c["C_m"], B * c["C_n"]])
    vd = va + tla * (K_MOTOR - va)
    f_prop = 0.5 * rho * S_PROP * vd * (vd - va)
    return f_aero, m_aero, f_prop


def reference_level_trim(va, rho, g):
    """Level trim of the reference equations (alpha = theta, u/w from alpha), by Newton."""
    from scipy.optimize import fsolve

    def res(z):
        alpha, de, tla = z
        f, m, fp = reference_forces_moments(rho, alpha, 0.0, va, 0, 0, 0, de, 0.0, tla)
        weight_body = MASS * g * np.array([-np.sin(alpha), 0.0, np.cos(alpha)])
        total = f + weight_body + np.array([fp, 0, 0])
        return [total[0], total[2], m[1]]

    return fsolve(res, [0.03, 0.04, 0.12], xtol=1e-12)


@pytest.fixture(scope="module")
def fdm():
    return X8Fdm()


def _evaluate(fdm, alpha, beta, va, pqr, de, da, tla=0.0, alt_m=200.0):
    u, v, w = va * np.cos(alpha) * np.cos(beta), va * np.sin(beta), va * np.sin(alpha) * np.cos(beta)
    x = np.array([0, 0, -alt_m, u, v, w, 0.1, 0.05, 0.3, *pqr])
    fdm.set_full_state(FullState(x, np.array([da, de, tla, 0.0])))


def test_table_properties_read_back(fdm):
    for name, value in TABLE.items():
        assert fdm.get_property(f"aero/x8/{name}") == pytest.approx(value, abs=1e-12), name
    assert fdm.get_property("aero/x8/C_n_delta_a") == -0.00339
    assert fdm.get_property("metrics/Sw-sqft") * 0.3048**2 == pytest.approx(S, rel=1e-6)
    assert fdm.get_property("metrics/bw-ft") * 0.3048 == pytest.approx(B, rel=1e-6)
    assert fdm.get_property("metrics/cbarw-ft") * 0.3048 == pytest.approx(C, rel=1e-6)
    assert fdm.get_property("inertia/mass-slugs") * 14.5939029 == pytest.approx(MASS, rel=1e-6)


def test_mass_balance_J_matrix_is_frd_with_negative_j13(fdm):
    j_kg_m2 = np.asarray(fdm.fdm.get_mass_balance().get_J()) * SLUG_FT2_TO_KG_M2
    np.testing.assert_allclose(j_kg_m2, J_FRD, atol=1e-6)
    assert j_kg_m2[0, 2] == pytest.approx(-0.9343, abs=1e-6)


POINTS = [
    # alpha, beta, Va, (p, q, r), delta_e, delta_a
    (0.03, 0.0, 18.0, (0.0, 0.0, 0.0), 0.037, 0.0),
    (0.12, -0.08, 22.0, (0.3, -0.2, 0.15), -0.2, 0.25),
    (-0.05, 0.15, 14.0, (-0.5, 0.4, -0.3), 0.3, -0.4),
]


@pytest.mark.parametrize("point", POINTS)
def test_coefficient_functions_match_table(fdm, point):
    alpha, beta, va, pqr, de, da = point
    _evaluate(fdm, alpha, beta, va, pqr, de, da)
    assert fdm.get_property("aero/alpha-rad") == pytest.approx(alpha, abs=1e-9)
    assert fdm.get_property("aero/beta-rad") == pytest.approx(beta, abs=1e-9)
    expected = reference_coefficients(alpha, beta, va, *pqr, de, da)
    for name, value in expected.items():
        assert fdm.get_property(f"aero/x8/{name}") == pytest.approx(value, abs=1e-9), name


def test_yaw_due_to_aileron_is_small_and_negative(fdm):
    """C_n_delta_a by finite difference of the evaluated function (the public file has +0.1202)."""
    values = []
    for da in (-0.1, 0.1):
        _evaluate(fdm, 0.05, 0.02, 18.0, (0.1, 0.0, 0.05), 0.0, da)
        values.append(fdm.get_property("aero/x8/C_n"))
    assert (values[1] - values[0]) / 0.2 == pytest.approx(-0.00339, abs=1e-9)


@pytest.mark.parametrize("point", POINTS)
def test_body_forces_and_moments_match_forces_m(fdm, point):
    alpha, beta, va, pqr, de, da = point
    tla = 0.6
    _evaluate(fdm, alpha, beta, va, pqr, de, da, tla=tla)
    rho = fdm.get_property("atmosphere/rho-slugs_ft3") * KG_M3_PER_SLUG_FT3
    f_ref, m_ref, fp_ref = reference_forces_moments(rho, alpha, beta, va, *pqr, de, da, tla)
    aero = fdm.fdm.get_aerodynamics()
    f_jsb = np.asarray(aero.get_forces()).ravel() * LBF_TO_N
    m_jsb = np.asarray(aero.get_moments_MRC()).ravel() * LBF_TO_N * 0.3048
    np.testing.assert_allclose(np.asarray(fdm.fdm.get_auxiliary().get_Tw2b()), wind_to_body(alpha, beta), atol=1e-9)
    v_body = np.array([np.cos(alpha) * np.cos(beta), np.sin(beta), np.sin(alpha) * np.cos(beta)])
    np.testing.assert_allclose(wind_to_body(alpha, beta)[:, 0], v_body, atol=1e-12)  # drag opposes the wind
    np.testing.assert_allclose(f_jsb, f_ref, rtol=1e-6, atol=1e-9)
    np.testing.assert_allclose(m_jsb, m_ref, rtol=1e-6, atol=1e-9)
    assert fdm.get_property("forces/fbx-external-lbs") * LBF_TO_N == pytest.approx(fp_ref, rel=1e-6)
    assert abs(fdm.get_property("moments/m-external-lbsft")) < 1e-12  # no propeller torque or offset


def test_propeller_figures_at_sea_level(fdm):
    """Gryte's 3.46 N at tla 0.1219 and 54.9 N at full throttle, Va = 18 m/s, rho = 1.225."""
    for tla, thrust_n in ((0.1219, 3.46), (1.0, 54.86)):
        _evaluate(fdm, 0.0, 0.0, 18.0, (0, 0, 0), 0.0, 0.0, tla=tla, alt_m=0.0)
        assert fdm.get_property("atmosphere/rho-slugs_ft3") * KG_M3_PER_SLUG_FT3 == pytest.approx(1.225, abs=1e-3)
        assert fdm.get_property("forces/fbx-external-lbs") * LBF_TO_N == pytest.approx(thrust_n, abs=0.01)  # 54.9 in the note is rounded


def test_rudder_is_accepted_and_has_no_effect(fdm):
    accelerations = []
    for rud in (-1.0, 0.0, 1.0):
        x = np.array([0, 0, -200, 18, 0.5, 0.5, 0.1, 0.03, 0, 0.1, 0.05, -0.1])
        fdm.set_full_state(FullState(x, np.array([0.05, 0.04, 0.2, rud * 0.5236]), np.array([0.1, 0.07, 0.2, rud])))
        fdm.run(24)
        assert fdm.get_property("fcs/x8/rudder-pos-rad") == pytest.approx(rud * np.radians(30), abs=1e-6)
        accelerations.append(fdm.x_ned())
    np.testing.assert_allclose(accelerations[0], accelerations[1], rtol=0, atol=1e-12)
    np.testing.assert_allclose(accelerations[2], accelerations[1], rtol=0, atol=1e-12)


def test_actuators_limit_lag_and_rate(fdm):
    x = np.array([0, 0, -200, 18, 0, 0.55, 0, 0.03, 0, 0, 0, 0])
    # Beyond the bounds: clipped to +-30 deg of equivalent deflection.
    fdm.set_full_state(FullState(x, np.zeros(4), np.array([-3.0, 3.0, 2.0, 0.0])))
    fdm.run(360)
    act = fdm.actuators()
    assert act[0] == pytest.approx(-np.radians(30), abs=1e-6)
    assert act[1] == pytest.approx(np.radians(30), abs=1e-6)
    assert act[2] == pytest.approx(1.0, abs=1e-6)
    # A small step stays below the rate limit: first-order lag, 63 % after tau = 0.05 s (6 steps).
    fdm.set_full_state(FullState(x, np.zeros(4), np.array([0.0, 0.02, 0.0, 0.0])))
    fdm.run(6)
    assert fdm.actuators()[1] / (0.02 * np.radians(30)) == pytest.approx(1 - np.exp(-1), abs=1e-9)
    # A large step is rate limited: 3.49 rad/s, i.e. 3.49/120 rad per step.
    fdm.set_full_state(FullState(x, np.zeros(4), np.array([0.0, 1.0, 0.0, 0.0])))
    fdm.run(2)
    assert fdm.actuators()[1] == pytest.approx(2 * 3.49 / 120, abs=1e-9)
    # Throttle: 0.2 s lag.
    fdm.set_full_state(FullState(x, np.zeros(4), np.array([0.0, 0.0, 0.5, 0.0])))
    fdm.run(24)
    assert fdm.actuators()[2] == pytest.approx(0.5 * (1 - np.exp(-1)), abs=1e-9)


@pytest.fixture(scope="module")
def x8():
    return X8.load()


def test_trim_18mps_200m_matches_gryte(x8):
    trim = x8.trim(18.0, 200.0)
    assert trim.residual < 1e-8
    assert trim.elevator_rad == pytest.approx(0.037, rel=0.10)
    assert 0.10 <= trim.throttle <= 0.15
    assert trim.pitch_rad == pytest.approx(0.03, abs=0.005)
    assert trim.density_kgm3 == pytest.approx(1.2017, abs=2e-4)
    assert trim.controls[1] == pytest.approx(trim.elevator_rad / np.radians(30), rel=1e-12)
    assert trim.controls[0] == pytest.approx(0.0, abs=1e-9) and trim.controls[3] == 0.0
    assert np.hypot(trim.u_mps, trim.w_mps) == pytest.approx(18.0, abs=1e-9)


def test_trim_equals_the_reference_equations_at_the_same_density_and_gravity(x8):
    """JSBSim's trim at sea level equals the trim of the independent forces.m implementation with
    JSBSim's own density and gravity there; with Gryte's rho = 1.225, g = 9.81 it is his 0.0370."""
    trim = x8.trim(18.0, 2.0)  # 2 m: clear of the ground contacts, rho 1.2248
    # JSBSim flies on the rotating WGS84 earth: at the origin (the equator) the weight is gravity
    # less the centrifugal acceleration of the earth's rotation.
    radius_m = 6378137.0 + 2.0
    g = x8.fdm.get_property("accelerations/gravity-ft_sec2") * 0.3048 - 7.292115e-5**2 * radius_m
    alpha, de, tla = reference_level_trim(18.0, trim.density_kgm3, g)
    assert trim.alpha_rad == pytest.approx(alpha, abs=2e-5)
    assert trim.elevator_rad == pytest.approx(de, abs=2e-5)
    assert trim.throttle == pytest.approx(tla, abs=2e-5)
    alpha_g, de_g, tla_g = reference_level_trim(18.0, 1.225, 9.81)
    assert de_g == pytest.approx(0.0370, abs=3e-4)
    assert tla_g == pytest.approx(0.1219, abs=1e-3)
    assert alpha_g == pytest.approx(0.0308, abs=3e-4)


def test_thirty_seconds_of_trim_hold_altitude_and_airspeed(x8):
    trim = x8.trim(18.0, 200.0)
    x8.set_state_ned(trim.state_ned(), trim.controls)
    for _ in range(30 * 120):
        x = x8.step(trim.controls)
        assert abs(-x[2] - 200.0) < 2.0
        assert abs(np.linalg.norm(x[3:6]) - 18.0) < 0.5
