"""A smooth trajectory from a logged flight's positions AND velocities (no ROS): a weighted
least-squares quintic B-spline, with the noise levels and the time offset between the two streams
estimated from the data themselves.

Why: an interpolating spline (e.g. cubic Hermite through the positions with the velocities as
slopes) must honour every sample exactly, so where the two streams disagree (GPS/EKF noise, a time
offset) it wiggles: on the ALFA flight that is ~1 g of spurious horizontal acceleration that a
platform then has to fly. A least-squares fit lets each sample pull in proportion to its accuracy.

The fit, per axis, minimises
    sum_i ((s(tp_i) - p_i) / sigma_p)^2 + sum_j ((s'(tv_j - lag) - v_j) / sigma_v)^2
        + integral (s'''(t) / jerk_scale)^2 dt
- sigma_v: white noise of the velocity stream, from its second differences: each sample against
  the line through its two neighbours (a smooth signal sampled fast leaves almost nothing; the
  noise gain is sqrt(1 + a^2 + b^2) for interpolation weights a, b), robust (MAD).
- lag: the constant time offset of the velocity stream: the value that makes the integrated
  velocity best explain each position step (closure residual dp - integral v dt), grid search.
- sigma_p: what is left of that closure residual at the best lag, which the two end positions of a
  step share: sigma_p^2 = (mean closure^2 - (sigma_v dt)^2) / 2, robust (MAD).
- jerk_scale: the prior on the jerk (a random process, as in a Kalman smoother) only decides what
  happens between samples; it is a physical scale (m/s^3), not a tuning of the data terms.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.interpolate import BSpline
from scipy.linalg import cho_factor, cho_solve

_MAD_TO_SIGMA = 1.4826  # a normal distribution's sigma / its median absolute deviation
SPLINE_DEGREE = 5  # quintic: continuous jerk, so the reference's body rates are smooth too
MIN_SAMPLES = 4  # fewer positions than this: nothing to average, interpolate instead


def robust_sigma(values: np.ndarray, axis: int = 0) -> np.ndarray:
    """sigma of a normal sample from its median absolute deviation (outliers do not inflate it)."""
    centred = values - np.median(values, axis=axis, keepdims=True)
    return _MAD_TO_SIGMA * np.median(np.abs(centred), axis=axis)


def velocity_noise_mps(t: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Per-axis white-noise sigma of a fast velocity stream (n, 3), from second differences: each
    sample against the line through its neighbours (exact for any spacing when the signal is
    locally linear), scaled by that residual's noise gain sqrt(1 + a^2 + b^2)."""
    a = ((t[2:] - t[1:-1]) / (t[2:] - t[:-2]))[:, None]  # weight of the earlier neighbour
    b = 1.0 - a
    residual = v[1:-1] - (a * v[:-2] + b * v[2:])
    return robust_sigma(residual / np.sqrt(1.0 + a**2 + b**2))


def _integral_table(t_v: np.ndarray, v: np.ndarray):
    """Cumulative trapezoid integral of the linearly interpolated velocity, for fast step sums."""
    cumulative = np.concatenate([np.zeros((1, 3)), np.cumsum(0.5 * (v[1:] + v[:-1]) * np.diff(t_v)[:, None], axis=0)])
    return cumulative


def _integrate(t_v, v, cumulative, a, b) -> np.ndarray:
    """Integral of the piecewise-linear velocity over [a_i, b_i] (inside the stream), (m, 3)."""

    def at(t):
        i = np.clip(np.searchsorted(t_v, t, side="right") - 1, 0, len(t_v) - 2)
        tau = (t - t_v[i])[:, None]
        slope = (v[i + 1] - v[i]) / (t_v[i + 1] - t_v[i])[:, None]
        return cumulative[i] + v[i] * tau + 0.5 * slope * tau**2

    return at(b) - at(a)


def closure_residual_m(t_p, p, t_v, v, lag_s: float) -> np.ndarray:
    """dp - integral v dt of each position step (m-1, 3), velocity read at t + lag_s; steps whose
    interval is not covered by the velocity stream are left out."""
    a, b = t_p[:-1] + lag_s, t_p[1:] + lag_s
    inside = (a >= t_v[0]) & (b <= t_v[-1])
    cumulative = _integral_table(t_v, v)
    return (np.diff(p, axis=0) - _integrate(t_v, v, cumulative, a, b))[inside]


def estimate_lag_s(t_p, p, t_v, v, max_lag_s: float = 0.5, step_s: float = 0.005) -> float:
    """The velocity stream's constant time offset (its sample stamped t measures the velocity at
    t - lag, so the velocity at time t is read at t + lag): least closure residual, grid search."""
    lags = np.arange(-max_lag_s, max_lag_s + 0.5 * step_s, step_s)
    cost = [np.mean(closure_residual_m(t_p, p, t_v, v, lag) ** 2) for lag in lags]
    return float(lags[int(np.argmin(cost))])


@dataclass(frozen=True)
class NoiseEstimate:
    position_sigma_m: np.ndarray  # (3,) per axis, NED
    velocity_sigma_mps: np.ndarray  # (3,)
    velocity_lag_s: float


def estimate_noise(t_p, p, t_v, v, estimate_lag: bool = True) -> NoiseEstimate:
    sigma_v = velocity_noise_mps(t_v, v)
    lag = estimate_lag_s(t_p, p, t_v, v) if estimate_lag else 0.0
    closure = closure_residual_m(t_p, p, t_v, v, lag)
    dt = float(np.median(np.diff(t_p)))
    var_p = 0.5 * (robust_sigma(closure) ** 2 - (sigma_v * dt) ** 2)
    floor_m = 1e-3  # a log rounded to the mm or an exactly consistent synthetic one
    return NoiseEstimate(np.sqrt(np.maximum(var_p, floor_m**2)), np.maximum(sigma_v, 1e-3), lag)


def _bspline_knots(t0: float, t1: float, spacing_s: float, degree: int) -> np.ndarray:
    n_intervals = max(1, int(np.ceil((t1 - t0) / spacing_s)))
    inner = np.linspace(t0, t1, n_intervals + 1)
    return np.concatenate([np.full(degree, t0), inner, np.full(degree, t1)])


def _basis(knots: np.ndarray, degree: int, t: np.ndarray, derivative: int = 0) -> np.ndarray:
    n = len(knots) - degree - 1
    spline = BSpline(knots, np.eye(n), degree, extrapolate=True)
    return (spline.derivative(derivative) if derivative else spline)(t)


def fit_smoothing_spline(t_p, p, t_v, v, noise: NoiseEstimate, knot_spacing_s: float = 0.25,
                         jerk_scale_mps3: float = 3.0, bias_knot_spacing_s: float = 2.0,
                         bias_scale_mps: float = 1.0) -> BSpline:
    """The least-squares quintic B-spline (vector valued, (3,) per time) of the module doc, over
    [t_p[0], t_p[-1]]; velocity samples outside that span are dropped. The velocity stream may
    carry a slowly varying bias b(t) (a cubic B-spline, knots every bias_knot_spacing_s, prior
    sigma bias_scale_mps), fitted alongside: the positions then own what is slower than that
    spacing, the velocities what is faster (a complementary filter); bias_knot_spacing_s <= 0
    fits no bias."""
    t0, t1 = float(t_p[0]), float(t_p[-1])
    knots = _bspline_knots(t0, t1, knot_spacing_s, SPLINE_DEGREE)
    inner = knots[SPLINE_DEGREE:-SPLINE_DEGREE]
    tv_true = t_v - noise.velocity_lag_s  # where each velocity sample really was
    keep = (tv_true >= t0) & (tv_true <= t1)
    tv_true, v = tv_true[keep], v[keep]
    b_p = _basis(knots, SPLINE_DEGREE, t_p)
    b_v = _basis(knots, SPLINE_DEGREE, tv_true, 1)
    # Jerk penalty integral by 4-point Gauss-Legendre per knot interval (exact for degree 5: s''' is
    # quadratic, its square quartic).
    nodes, weights = np.polynomial.legendre.leggauss(4)
    half = 0.5 * np.diff(inner)
    t_q = (0.5 * (inner[:-1] + inner[1:])[:, None] + half[:, None] * nodes[None, :]).ravel()
    w_q = (half[:, None] * weights[None, :]).ravel()
    b_j = _basis(knots, SPLINE_DEGREE, t_q, 3) * np.sqrt(w_q)[:, None] / jerk_scale_mps3
    n_s = b_p.shape[1]
    if bias_knot_spacing_s > 0.0:
        b_b = _basis(_bspline_knots(t0, t1, bias_knot_spacing_s, 3), 3, tv_true)
    else:
        b_b = np.zeros((len(tv_true), 0))
    n_b = b_b.shape[1]
    coefficients = np.empty((n_s, 3))
    # Normal equations (a few hundred unknowns, well conditioned by the jerk and bias priors).
    prior = np.zeros((n_s + n_b, n_s + n_b))
    prior[:n_s, :n_s] = b_j.T @ b_j
    prior[n_s:, n_s:] = np.eye(n_b) / bias_scale_mps**2
    g_pp = b_p.T @ b_p
    b_vb = np.hstack([b_v, b_b])
    g_vv = b_vb.T @ b_vb
    for axis in range(3):
        w_p, w_v = noise.position_sigma_m[axis] ** -2, noise.velocity_sigma_mps[axis] ** -2
        lhs = prior + w_v * g_vv
        lhs[:n_s, :n_s] += w_p * g_pp
        rhs = w_v * (b_vb.T @ v[:, axis])
        rhs[:n_s] += w_p * (b_p.T @ p[:, axis])
        coefficients[:, axis] = cho_solve(cho_factor(lhs), rhs)[:n_s]
    return BSpline(knots, coefficients, SPLINE_DEGREE, extrapolate=True)
