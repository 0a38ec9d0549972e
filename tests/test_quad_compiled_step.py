"""The simulator's compiled step (compiled_step.py) is the Python integrator of the same equations,
to round-off, for both integrators, with and without wind, for a plant that is not the vehicle."""

from __future__ import annotations

import numpy as np
import pytest
from q2p_quad_sim.sim import QuadSim, plant_params
from q2p_vehicle.params import QuadParams

from q2p_quad_sim import compiled_step
from q2p_vehicle import compiled, dynamics


def _python_step(params, integrator, x, u, wind, h):
    return dynamics.INTEGRATORS[integrator](lambda x_, u_: dynamics.numeric_dynamics(x_, u_, params, wind), x, u, h)


@pytest.mark.parametrize("integrator", sorted(dynamics.INTEGRATORS))
@pytest.mark.parametrize("with_wind", [False, True])
def test_compiled_step_is_the_python_step(integrator, with_wind):
    params = plant_params(QuadParams(), mass_scale=1.3, drag_scale=0.7, thrust_loss_fraction=0.1)
    step = compiled_step.step_for(params, integrator)
    assert step.compiled == (compiled.compiler() is not None)
    rng = np.random.default_rng(3)
    for _ in range(200):
        x = rng.normal(size=12) * np.repeat([50.0, 10.0, 0.5, 2.0], 3)
        u = rng.uniform(0.0, 1.0, 4)
        wind = rng.normal(size=3) * 5.0 if with_wind else None
        expected = _python_step(params, integrator, x, u, wind, 0.005)
        np.testing.assert_allclose(step(x, u, wind, 0.005), expected, rtol=1e-14, atol=1e-13)


def test_a_different_vehicle_gets_its_own_step():
    light = QuadParams()
    heavy = plant_params(light, mass_scale=2.0)
    assert compiled_step.step_for(light, "rk4") is compiled_step.step_for(light, "rk4")
    x, u = np.zeros(12), dynamics.hover_command(light)
    # The light quad hovers on its hover command; the heavy one sinks on it.
    assert abs(compiled_step.step_for(light, "rk4")(x, u, None, 0.1)[5]) < 1e-9
    assert compiled_step.step_for(heavy, "rk4")(x, u, None, 0.1)[5] > 0.1


def test_quad_sim_flies_the_compiled_step():
    sim = QuadSim(QuadParams(), integrator="rk4", substeps=2, wind_ned_mps=(2.0, -1.0, 0.0))
    x0 = sim.state
    u = dynamics.hover_command(sim.params) + np.array([0.02, 0.0, 0.02, 0.0])
    x = sim.step(u, 0.01)
    expected = x0
    for _ in range(2):
        expected = _python_step(sim.params, "rk4", expected, u, np.array([2.0, -1.0, 0.0]), 0.005)
    np.testing.assert_allclose(x, expected, rtol=1e-14, atol=1e-13)
