"""q2p_msgs_py.frames: NED/FRD <-> ENU/FLU, checked against geometry, not against itself."""

import numpy as np
import pytest
from q2p_msgs_py.validation import MessageRejected

from q2p_msgs_py import frames, wire


def random_states(n, seed=0):
    rng = np.random.default_rng(seed)
    x = rng.uniform(-50.0, 50.0, size=(n, 12))
    x[:, frames.ROLL] = rng.uniform(-np.pi, np.pi, n)
    x[:, frames.PITCH] = rng.uniform(-1.5, 1.5, n)  # away from the Euler singularity at +-90 deg
    x[:, frames.YAW] = rng.uniform(-np.pi, np.pi, n)
    return x


def test_state_round_trip_1000_random_states():
    x_ned = random_states(1000)
    back = frames.state_enu_to_ned(frames.state_ned_to_enu(x_ned))
    diff = back - x_ned
    diff[:, 6:9] = frames.wrap_angle_rad(diff[:, 6:9])
    assert np.max(np.abs(diff)) < 1e-12


def test_level_north_is_yaw_plus_90_in_enu():
    roll, pitch, yaw = frames.euler_ned_frd_to_enu_flu(0.0, 0.0, 0.0)
    assert np.degrees(yaw) == pytest.approx(90.0)
    assert roll == 0.0 and pitch == 0.0
    # Heading east (NED yaw +90) is ENU yaw 0; heading west is +-180.
    assert frames.euler_ned_frd_to_enu_flu(0.0, 0.0, np.pi / 2)[2] == pytest.approx(0.0)
    assert abs(frames.euler_ned_frd_to_enu_flu(0.0, 0.0, -np.pi / 2)[2]) == pytest.approx(np.pi)


def test_position_axes():
    # 1 m north, 2 m east, 3 m down -> x east 2, y north 1, z up -3.
    assert np.allclose(frames.ned_to_enu_position([1.0, 2.0, 3.0]), [2.0, 1.0, -3.0])


def test_body_rates_frd_to_flu():
    p, q, r = 0.1, -0.2, 0.3
    assert np.allclose(frames.frd_to_flu_vector([p, q, r]), [p, -q, -r])
    x = np.zeros(12)
    x[frames.RATES_BODY] = p, q, r
    assert np.allclose(frames.state_ned_to_enu(x)[9:12], [p, -q, -r])


def test_nose_up_is_negative_pitch_about_flu_y():
    # Nose up in FRD (theta > 0) points the FLU nose (x) upward in ENU.
    rot_ned = frames.euler_to_rotation(0.0, 0.3, 0.0)
    q = frames.quat_ned_frd_to_enu_flu(frames.euler_to_quat_wxyz(0.0, 0.3, 0.0))
    nose_enu = frames.quat_to_rotation(q) @ np.array([1.0, 0.0, 0.0])
    assert nose_enu[2] > 0.0  # up
    assert nose_enu[1] > 0.0  # still north
    nose_ned = rot_ned @ np.array([1.0, 0.0, 0.0])
    assert np.allclose(nose_enu, frames.ned_to_enu_position(nose_ned))


def test_quaternion_conversion_agrees_with_rotation_matrices():
    x = random_states(200, seed=1)
    t_enu_ned = np.array([[0.0, 1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, -1.0]])
    t_frd_flu = np.diag([1.0, -1.0, -1.0])
    for roll, pitch, yaw in x[:, frames.EULER]:
        r_ned_frd = frames.euler_to_rotation(roll, pitch, yaw)
        r_enu_flu = t_enu_ned @ r_ned_frd @ t_frd_flu
        q = frames.quat_ned_frd_to_enu_flu(frames.euler_to_quat_wxyz(roll, pitch, yaw))
        assert np.allclose(frames.quat_to_rotation(q), r_enu_flu, atol=1e-12)
        # and the Euler shortcut describes the same rotation
        e = frames.euler_ned_frd_to_enu_flu(roll, pitch, yaw)
        assert np.allclose(frames.euler_to_rotation(*e), r_enu_flu, atol=1e-12)


def test_euler_quaternion_matrix_consistency():
    for roll, pitch, yaw in random_states(100, seed=2)[:, 6:9]:
        q = frames.euler_to_quat_wxyz(roll, pitch, yaw)
        assert np.allclose(frames.quat_to_rotation(q), frames.euler_to_rotation(roll, pitch, yaw), atol=1e-12)
        back = frames.quat_to_euler(q)
        assert np.allclose(frames.wrap_angle_rad(np.array(back) - [roll, pitch, yaw]), 0.0, atol=1e-9)


def test_world_velocity_of_pitched_aircraft_climbs():
    x = np.zeros(12)
    x[frames.VEL_U] = 18.0
    x[frames.PITCH] = 0.1  # nose up
    v_ned = frames.velocity_world_from_state_ned(x)
    assert v_ned[2] < 0.0  # climbing: down velocity negative
    assert np.linalg.norm(v_ned) == pytest.approx(18.0)


# --- cross-check against scipy.spatial.transform.Rotation (an independent implementation) ------
# T_ENU_NED maps NED coordinates to ENU, T_FRD_FLU maps FLU body coordinates to FRD.
T_ENU_NED = np.array([[0.0, 1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, -1.0]])
T_FRD_FLU = np.diag([1.0, -1.0, -1.0])


def scipy_random(n, seed):
    from scipy.spatial.transform import Rotation

    rot = Rotation.random(n, random_state=seed)
    # Drop the few within 1e-3 rad of the Euler singularity (pitch +-90 deg): there roll and yaw
    # are not separate, and each implementation picks its own split.
    ypr = rot.as_euler("ZYX")
    return rot[np.abs(ypr[:, 1]) < 0.5 * np.pi - 1e-3]


def same_quaternion(a, b, atol=1e-12):
    """q and -q are the same attitude."""
    a, b = np.asarray(a), np.asarray(b)
    sign = np.where(np.sum(a * b, axis=-1, keepdims=True) < 0.0, -1.0, 1.0)
    return np.allclose(a, sign * b, atol=atol)


def test_euler_matrix_and_quaternion_agree_with_scipy_both_ways():
    from scipy.spatial.transform import Rotation

    rot = scipy_random(2000, seed=11)
    yaw, pitch, roll = rot.as_euler("ZYX").T  # scipy: intrinsic z-y'-x'' = our ZYX (yaw, pitch, roll)
    # Euler -> matrix, quaternion
    np.testing.assert_allclose(frames.euler_to_rotation(roll, pitch, yaw), rot.as_matrix(), atol=1e-12)
    assert same_quaternion(frames.euler_to_quat_wxyz(roll, pitch, yaw), rot.as_quat(scalar_first=True))
    # matrix, quaternion -> Euler
    for got in (frames.rotation_to_euler(rot.as_matrix()), frames.quat_to_euler(rot.as_quat(scalar_first=True))):
        np.testing.assert_allclose(np.stack(got, axis=-1), np.stack([roll, pitch, yaw], axis=-1), atol=1e-9)
    # quaternion -> matrix, also unnormalized input
    q = rot.as_quat(scalar_first=True) * 3.0
    np.testing.assert_allclose(frames.quat_to_rotation(q), rot.as_matrix(), atol=1e-12)
    # Euler -> matrix -> scipy -> Euler: the same angles back
    back = Rotation.from_matrix(frames.euler_to_rotation(roll, pitch, yaw)).as_euler("ZYX")
    np.testing.assert_allclose(back, np.stack([yaw, pitch, roll], axis=-1), atol=1e-9)


def test_quaternion_product_is_scipys_composition():
    a, b = scipy_random(500, seed=12), scipy_random(500, seed=13)
    n = min(len(a), len(b))
    a, b = a[:n], b[:n]
    got = frames.quat_multiply(a.as_quat(scalar_first=True), b.as_quat(scalar_first=True))
    assert same_quaternion(got, (a * b).as_quat(scalar_first=True))


def test_ned_frd_to_enu_flu_agrees_with_scipy_both_ways():
    from scipy.spatial.transform import Rotation

    rot_ned_frd = scipy_random(2000, seed=14)
    rot_enu_flu = Rotation.from_matrix(T_ENU_NED @ rot_ned_frd.as_matrix() @ T_FRD_FLU)
    q_ned = rot_ned_frd.as_quat(scalar_first=True)
    q_enu = rot_enu_flu.as_quat(scalar_first=True)
    # quaternions, both directions; w >= 0 as the module promises
    got_enu = frames.quat_ned_frd_to_enu_flu(q_ned)
    assert same_quaternion(got_enu, q_enu) and np.all(got_enu[:, 0] >= 0.0)
    # the written-out form is the two products with the fixed quaternions
    products = frames.quat_multiply(frames.quat_multiply(frames.Q_ENU_FROM_NED_WXYZ, q_ned), frames.Q_FRD_FROM_FLU_WXYZ)
    assert same_quaternion(got_enu, products, atol=1e-15)
    assert same_quaternion(frames.quat_enu_flu_to_ned_frd(q_enu), q_ned)
    # Euler angles, both directions
    ned = rot_ned_frd.as_euler("ZYX")
    enu = rot_enu_flu.as_euler("ZYX")
    ok = np.abs(enu[:, 1]) < 0.5 * np.pi - 1e-3
    roll, pitch, yaw = frames.euler_ned_frd_to_enu_flu(ned[ok, 2], ned[ok, 1], ned[ok, 0])
    np.testing.assert_allclose(frames.wrap_angle_rad(np.stack([yaw, pitch, roll], axis=-1) - enu[ok]), 0.0, atol=1e-9)
    roll, pitch, yaw = frames.euler_enu_flu_to_ned_frd(enu[ok, 2], enu[ok, 1], enu[ok, 0])
    np.testing.assert_allclose(frames.wrap_angle_rad(np.stack([yaw, pitch, roll], axis=-1) - ned[ok]), 0.0, atol=1e-9)
    # world vectors and body vectors map as the fixed rotations do
    v = np.random.default_rng(15).normal(size=(100, 3))
    np.testing.assert_allclose(frames.ned_to_enu_vector(v), v @ T_ENU_NED.T)
    np.testing.assert_allclose(frames.frd_to_flu_vector(v), v @ T_FRD_FLU.T)


def test_scipy_rotation_and_rotation_vector_keep_the_scalar_first_convention():
    rot = scipy_random(300, seed=16)
    q = rot.as_quat(scalar_first=True)
    np.testing.assert_allclose(frames.scipy_rotation(q).as_matrix(), frames.quat_to_rotation(q), atol=1e-12)
    assert same_quaternion(frames.scipy_rotation(rot=rot.as_matrix()).as_quat(scalar_first=True), q)
    np.testing.assert_allclose(frames.rotation_vector(rot.as_matrix()), rot.as_rotvec(), atol=1e-9)
    # 0.3 rad about body z
    assert np.allclose(frames.rotation_vector(frames.euler_to_rotation(0.0, 0.0, 0.3)), [0.0, 0.0, 0.3])
    with pytest.raises(ValueError):
        frames.scipy_rotation()


def test_attitude_error_is_sin_angle_times_axis_of_the_relative_rotation():
    rot, rot_desired = scipy_random(400, seed=17), scipy_random(400, seed=18)
    n = min(len(rot), len(rot_desired))
    rot, rot_desired = rot[:n], rot_desired[:n]
    rotvec = (rot_desired.inv() * rot).as_rotvec()  # R_d^T R: the body's rotation away from R_d
    angle = np.linalg.norm(rotvec, axis=-1, keepdims=True)
    expected = np.sin(angle) * rotvec / angle
    got = frames.attitude_error(rot.as_matrix(), rot_desired.as_matrix())
    np.testing.assert_allclose(got, expected, atol=1e-12)
    # one pair at a time gives the same numbers as the batch
    np.testing.assert_array_equal(frames.attitude_error(rot.as_matrix()[0], rot_desired.as_matrix()[0]), got[0])
    assert np.allclose(frames.attitude_error(np.eye(3), np.eye(3)), 0.0)


def test_rotation_vector_maps_agree_with_scipy_down_to_tiny_angles():
    from scipy.spatial.transform import Rotation

    rng = np.random.default_rng(19)
    axes = rng.normal(size=(400, 3))
    axes /= np.linalg.norm(axes, axis=1, keepdims=True)
    # Angles from 1e-9 rad (the series) through the series' edge to pi.
    angles = np.concatenate([np.geomspace(1e-9, 2e-3, 200), rng.uniform(2e-3, np.pi, 200)])
    rotvec = axes * angles[:, None]
    q = frames.quat_from_rotvec(rotvec)
    assert same_quaternion(q, Rotation.from_rotvec(rotvec).as_quat(scalar_first=True))
    np.testing.assert_allclose(frames.quat_to_rotvec(q), rotvec, atol=1e-12)
    # Either sign of a quaternion is one rotation: the same rotation vector.
    np.testing.assert_allclose(frames.quat_to_rotvec(-q), rotvec, atol=1e-12)
    np.testing.assert_allclose(frames.quat_multiply(q, frames.quat_conjugate(q)), np.tile([1.0, 0, 0, 0], (400, 1)), atol=1e-15)


def test_quat_slerp_equals_scipy_slerp_and_holds_the_samples():
    from scipy.spatial.transform import Slerp

    rot = scipy_random(60, seed=20)
    times = np.cumsum(np.random.default_rng(21).uniform(0.01, 0.3, len(rot)))
    q = rot.as_quat(scalar_first=True)
    slerp = frames.QuatSlerp(times, q)
    t = np.concatenate([times, np.random.default_rng(22).uniform(times[0], times[-1], 500)])
    assert same_quaternion(slerp(t), Slerp(times, rot)(t).as_quat(scalar_first=True))
    assert same_quaternion(slerp(times), q)
    with pytest.raises(ValueError, match="increase"):
        frames.QuatSlerp(times[::-1], q)
    with pytest.raises(ValueError, match="one quaternion each"):
        frames.QuatSlerp(times, q[:-1])


def _states(n: int, seed: int = 3) -> np.ndarray:
    rng = np.random.default_rng(seed)
    x = rng.normal(size=(n, frames.STATE_SIZE)) * 5.0
    x[:, frames.EULER] = rng.uniform(-np.pi, np.pi, (n, 3))
    x[:4, frames.PITCH] = [0.5 * np.pi, -0.5 * np.pi, 0.0, -0.0]
    return x


def test_wire_quaternions_of_known_attitudes():
    """The wire's ENU <- FLU quaternion of NED/FRD Euler angles: heading north is ENU yaw +90 deg,
    east is the identity, roll and pitch (nose up is negative about FLU y) about the FLU axes."""
    c, s = np.cos, np.sin
    cases = [  # (roll, pitch, yaw) NED/FRD -> (w, x, y, z)
        ((0.0, 0.0, 0.0), (np.sqrt(0.5), 0.0, 0.0, np.sqrt(0.5))),
        ((0.0, 0.0, 0.5 * np.pi), (1.0, 0.0, 0.0, 0.0)),
        ((0.2, 0.0, 0.5 * np.pi), (c(0.1), s(0.1), 0.0, 0.0)),
        ((0.0, 0.3, 0.5 * np.pi), (c(0.15), 0.0, -s(0.15), 0.0)),
        ((0.0, 0.0, np.pi), (np.sqrt(0.5), 0.0, 0.0, -np.sqrt(0.5))),  # south: ENU yaw -90 deg
    ]
    x = np.zeros((len(cases), frames.STATE_SIZE))
    x[:, frames.EULER] = [euler for euler, _ in cases]
    values = wire.wire_from_states(x)
    np.testing.assert_allclose(values[:, 3:7], [q for _, q in cases], rtol=0, atol=1e-15)
    assert np.all(values[:, 3] >= 0.0)


def test_the_wire_quaternion_turns_body_axes_as_the_euler_rotation_does():
    """Every body axis, FLU through the wire's quaternion, lands on the ENU image of the same axis
    turned by frames.euler_to_rotation (NED <- FRD)."""
    x = _states(500)
    rot_enu_flu = frames.quat_to_rotation(wire.wire_from_states(x)[:, 3:7])
    rot_ned_frd = frames.euler_to_rotation(x[:, frames.ROLL], x[:, frames.PITCH], x[:, frames.YAW])
    for axis_frd in np.eye(3):
        axis_enu = frames.ned_to_enu_vector(rot_ned_frd @ axis_frd)
        np.testing.assert_allclose(rot_enu_flu @ frames.frd_to_flu_vector(axis_frd), axis_enu, rtol=0, atol=1e-14)


def test_states_come_back_from_the_wire_off_unit_quaternions_too():
    """wire -> state inverts state -> wire to round-off (Euler angles wrapped, away from gimbal
    lock), a quaternion scaled by 0.6-1.4 reads as the unit one, and gimbal lock gives +-90 deg."""
    x = _states(3000, seed=5)
    x[:4, frames.PITCH] = 0.3
    x[:, frames.PITCH] = np.clip(x[:, frames.PITCH], -1.4, 1.4)
    values = wire.wire_from_states(x)
    back = wire.states_from_wire(values)
    diff = back - x
    diff[:, frames.EULER] = frames.wrap_angle_rad(diff[:, frames.EULER])
    assert np.max(np.abs(diff)) < 1e-12
    scaled = values.copy()
    scaled[:, 3:7] *= np.random.default_rng(6).uniform(0.6, 1.4, len(x))[:, None]
    diff = wire.states_from_wire(scaled) - back
    diff[:, frames.EULER] = frames.wrap_angle_rad(diff[:, frames.EULER])
    assert np.max(np.abs(diff)) < 1e-12
    locked = np.zeros((2, frames.STATE_SIZE))
    locked[:, frames.PITCH] = 0.5 * np.pi, -0.5 * np.pi
    np.testing.assert_allclose(wire.states_on_wire(locked)[:, frames.PITCH], [0.5 * np.pi, -0.5 * np.pi], rtol=0, atol=1e-7)


def test_wire_shapes_and_an_empty_batch():
    assert wire.wire_from_states(np.zeros(12)).shape == (1, 13)
    assert wire.states_on_wire(np.zeros(12)).shape == (12,)
    assert wire.states_from_wire(np.zeros((0, 13))).shape == (0, 12)
    with pytest.raises(ValueError):
        wire.wire_from_states(np.zeros(11))
    with pytest.raises(ValueError):
        wire.states_from_wire(np.zeros((2, 12)))


@pytest.mark.parametrize("j, value, field", [(5, np.nan, "[0].orientation[2]"), (11, np.inf, "[0].angular[1]"), (3, 2.0, "[0].orientation")])
def test_one_bad_state_is_rejected_as_in_a_batch(j, value, field):
    values = wire.wire_from_states(_states(5)[4:])
    values[0, j] = value
    with pytest.raises(MessageRejected) as one:
        wire.states_from_wire(values)
    with pytest.raises(MessageRejected) as batch:
        wire.states_from_wire(np.concatenate([wire.wire_from_states(_states(6, seed=8)[4:]), values]))
    assert one.value.field == field and str(one.value).replace("[0]", "[2]") == str(batch.value)


def test_quat_to_euler_is_the_rotation_matrix_route_to_the_last_bit():
    q = np.random.default_rng(4).normal(size=(2000, 4))
    q[:3] = [[1.0, 0.0, 0.0, 0.0], [0.5, 0.5, 0.5, 0.5], [np.sqrt(0.5), 0.0, np.sqrt(0.5), 0.0]]  # gimbal lock
    for fast, full in zip(frames.quat_to_euler(q), frames.rotation_to_euler(frames.quat_to_rotation(q)), strict=True):
        assert np.array_equal(fast, full)


def test_wire_positions_velocities_and_rates_are_the_frames_maps_exactly():
    x = _states(500)
    values = wire.wire_from_states(x)
    x_enu = frames.state_ned_to_enu(x)
    assert np.array_equal(values[:, 0:3], frames.ned_to_enu_position(x[:, frames.POS]))
    assert np.array_equal(values[:, 7:10], x_enu[:, frames.VEL_BODY])
    assert np.array_equal(values[:, 10:13], x_enu[:, frames.RATES_BODY])
    assert np.array_equal(np.signbit(values[:, 7:13]), np.signbit(np.c_[x_enu[:, frames.VEL_BODY], x_enu[:, frames.RATES_BODY]]))
    back = wire.states_from_wire(values)
    assert np.array_equal(back[:, frames.POS], x[:, frames.POS])
    assert np.array_equal(back[:, frames.VEL_BODY], x[:, frames.VEL_BODY])
    assert np.array_equal(back[:, frames.RATES_BODY], x[:, frames.RATES_BODY])
    # A batch is its rows: the loop converts a tick's target steps at once, the nodes one by one.
    on_wire = wire.states_on_wire(x[:9])
    for i in range(9):
        assert np.array_equal(on_wire[i], wire.states_on_wire(x[i]))


def test_threads_converting_one_state_at_a_time_each_get_their_own_states():
    """One state goes through buffers bound once per thread: nodes convert on executor threads."""
    from concurrent.futures import ThreadPoolExecutor

    batches = [_states(400, seed=20 + k) for k in range(4)]

    def one_by_one(x):
        values = [wire.wire_from_states(row)[0] for row in x]
        return np.array(values), np.array([wire.states_from_wire(v[None, :])[0] for v in values])

    with ThreadPoolExecutor(max_workers=4) as pool:
        results = list(pool.map(one_by_one, batches))
    for x, (values, back) in zip(batches, results, strict=True):
        assert np.array_equal(values, wire.wire_from_states(x))
        assert np.array_equal(back, wire.states_from_wire(wire.wire_from_states(x)))
