"""What several benchmarks share: where they write, timing statistics, the closed loop's controller
and the sim profile's MPC and plants (MPC core + platform core, no ROS)."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
from q2p_mpc_node.config import MpcConfig

CONTROL_PERIOD_S = 0.02  # the sim profile's 50 Hz
SIM_DT_S = 0.005
STEADY_FROM_S = 15.0  # steady error: RMS of |error| from here to the end of a 20 s run


def repo_dir() -> Path:
    """The repository root when run from the source tree, else the working directory (an installed
    package writes under ./runs, as the launcher does)."""
    repo = Path(__file__).resolve().parents[3]
    if (repo / "src" / "q2p_bench").is_dir() and (repo / "config").is_dir():
        return repo
    return Path.cwd()


BENCH_DIR = repo_dir() / "runs" / "bench"




def ms_stats(times_s) -> dict:
    """Median, p99 and max in milliseconds of times in seconds (None each when there are none)."""
    ms = 1e3 * np.asarray(times_s)
    if ms.size == 0:
        return {"median": None, "p99": None, "max": None}
    return {"median": float(np.median(ms)), "p99": float(np.percentile(ms, 99)), "max": float(np.max(ms))}


def make_controller(params, **config):
    """The node's guarded controller around a solver of MpcConfig(**config)."""
    from q2p_mpc_node.guard import SafeController
    from q2p_mpc_node.solvers import make_solver

    return SafeController(make_solver(MpcConfig(**config), params))


def run_scenario(params, scenario, duration_s, x0=None, t0_s=0.0, **config):
    """One closed loop on a scenario's reference from its engagement state (or x0 at t0_s)."""
    from q2p_mpc_node.closed_loop import run_closed_loop
    from q2p_quad_sim.sim import QuadSim

    controller = make_controller(params, **config)
    sim = QuadSim(params, x0_ned=scenario.x0_ned if x0 is None else x0)
    return run_closed_loop(controller, sim, scenario.reference, duration_s, t0_s=t0_s)


def sim_yaml_config(solver: str) -> MpcConfig:
    """The MPC of config/sim.yaml's mpc section with `solver` (the parameters MpcConfig knows)."""
    from q2p_bringup import config as cfg

    section = cfg.load_profile("sim").params_for("mpc")  # its own section and the wildcard's, as rcl merges them
    known = set(MpcConfig.__dataclass_fields__)
    return MpcConfig.from_mapping({**{k: v for k, v in section.items() if k in known}, "solver": solver})


def profile_config(yaw_weight: float | None = None, overrides: dict | None = None):
    """The sim profile's MPC configuration and vehicle (as its mpc node gets them); yaw_weight
    replaces the yaw entry of its state_weights (the heading trade-off of the MPC's README),
    overrides set MPC parameters."""
    from q2p_bringup.mimicry_loop import node_params
    from q2p_vehicle.params import QuadParams

    p = dict(node_params("sim", "pitch_disturbance")["mpc"])
    if yaw_weight is not None:
        weights = list(p["state_weights"])
        weights[8] = float(yaw_weight)
        p["state_weights"] = weights
    p.update(overrides or {})
    return MpcConfig.from_node_values(p), QuadParams.from_values(p)


def build_sim(vehicle, cell: dict, x0):
    """The plant of one robustness cell: the vehicle changed as `cell` says (plant scales,
    quadratic drag, motor lag and model, wind and gusts), integrated in SIM_DT_S steps."""
    from q2p_quad_sim.gusts import DrydenGusts
    from q2p_quad_sim.sim import QuadSim, plant_params

    plant = plant_params(vehicle, **cell.get("plant", {}))
    if "quadratic_drag" in cell:
        plant = dataclasses.replace(plant, quadratic_drag_n_per_mps2=cell["quadratic_drag"])
    lag = cell.get("lag_s", 0.0)
    gust = cell.get("gust_std_mps", 0.0)
    return QuadSim(
        plant, substeps=int(round(CONTROL_PERIOD_S / SIM_DT_S)), motor_lag=lag > 0.0, motor_lag_s=lag or 0.03,
        motor_model=cell.get("motor_model", "thrust"), wind_ned_mps=cell.get("wind_ned_mps", (0.0, 0.0, 0.0)),
        gusts=DrydenGusts(gust, 200.0, seed=1) if gust > 0.0 else None, x0_ned=x0,
    )
