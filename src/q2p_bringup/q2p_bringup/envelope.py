"""`make envelope` (`q2p-envelope`): the quad's mimicry envelope, mapped on the in-process loop.

A sweep of X8 control pulses and quad sizes, each cell one run of q2p_bringup.mimicry_loop (the
loop the lock-step graph flies, without ROS): at PULSE_AT_S an aileron (left, the roll disturbance)
or elevator (nose up, the pitch disturbance) pulse of a fraction of full deflection for a duration,
then trim, flown for AFTER_PULSE_S more; the quad's thrust-to-weight set through the vehicle's
max_thrust_per_motor_n, for the simulated quad and the MPC's model alike. Per cell:

- max_position_error_m, altitude_departure_m, saturated_time_s: the launcher's report
  (q2p_bringup.report.compute_report), the same numbers a graph run reports;
- recapture_time_s: from the pulse's end until the error is under RECAPTURE_WITHIN_M for the rest
  of the run (0: never over it after the pulse; null: not back by the end);
- margin_warning_s: how long before the error first passed 1 m the MPC's `mimicry_margin` went to
  zero (the report's margin_warning_time_s; null where the error never passed 1 m);
- flyable_from_s, recapture_after_flyable_s: when the target became flyable for good (the margin
  positive from then to the end, not before the pulse's end; null: not flyable at the end: the
  X8 is still beyond the quad), and the recapture time from then (null: not back by the end);
- verdict "lost" if the platform crashed (quad_sim's ground), the error passed LOST_ERROR_M, or the
  tilt at the end is beyond the MPC's max_tilt_rad + TILT_MARGIN_RAD; else "held".

The cells run in parallel over the cores (one loop per worker and vehicle: the MPC's compiled
CasADi code is built once, then loaded from its cache). Writes runs/envelope/envelope.json and one
heat-map PNG per metric and surface, and prints the answer to the paper's sizing question: the
smallest thrust-to-weight at which every pulse the paper flew is tracked within 1 m.

    q2p-envelope [--quick] [--jobs N] [--out DIR] [--thrust-to-weight TW ...] [--amplitudes A ...]
                 [--durations S ...] [--surfaces aileron elevator]   (the last four: a sub-grid)
"""

from __future__ import annotations

import argparse
import json
import math
import os
import sys
import time
from collections.abc import Iterable, Sequence
from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np

from q2p_msgs_py import frames

from . import config as cfg

SURFACE_SCENARIOS = {"aileron": "roll_disturbance", "elevator": "pitch_disturbance"}
PULSE_AT_S = 2.0  # after the engagement transient (8 cm at 0.5 s, mm by 2 s: test_mimicry_loop)
AFTER_PULSE_S = 8.0  # the paper's roll run recaptures within ~7 s of its pulse
RECAPTURE_WITHIN_M = 1.0
TRACKED_WITHIN_M = 1.0  # the sizing question's bar
LOST_ERROR_M = 50.0
TILT_MARGIN_RAD = math.radians(20.0)
MARGIN_NOTE = "margin_warning_s: the report's margin_warning_time_s (null: no error above 1 m to warn of)"
METRICS = ("max_position_error_m", "altitude_departure_m", "saturated_time_s", "recapture_time_s", "margin_warning_s",
           "chatter_fraction")

# The pulses the paper flew (Experiments, "Disturbance Tracking"): 50 % for 0.2 s, elevator and
# aileron. Its aileron was the public X8 file's, twice our faithful X8's authority: the same
# deflection is our 100 % (config/scenarios/roll_disturbance_paper.yaml). Both are asked.
PAPER_PULSES = (
    ("pitch disturbance", "elevator", 0.5, 0.2),
    ("roll disturbance, our X8", "aileron", 0.5, 0.2),
    ("roll disturbance, the paper's doubled aileron", "aileron", 1.0, 0.2),
)


@dataclass(frozen=True)
class Grid:
    thrust_to_weight: tuple[float, ...]
    amplitudes: tuple[float, ...]  # fraction of full deflection
    durations_s: tuple[float, ...]
    surfaces: tuple[str, ...] = ("aileron", "elevator")

    def cells(self) -> list[Cell]:
        return [
            Cell(s, a, d, tw)
            for tw in self.thrust_to_weight for s in self.surfaces for a in self.amplitudes for d in self.durations_s
        ]


FULL_GRID = Grid((1.5, 2.0, 2.5, 3.0), (0.25, 0.5, 0.75, 1.0), (0.2, 0.4, 0.6, 0.8, 1.0))
QUICK_GRID = Grid((2.0,), (0.5, 1.0), (0.2,), ("aileron",))


@dataclass(frozen=True)
class Cell:
    surface: str
    amplitude: float
    duration_s: float
    thrust_to_weight: float

    @property
    def scenario(self) -> str:
        return SURFACE_SCENARIOS[self.surface]

    @property
    def pulse_end_s(self) -> float:
        return PULSE_AT_S + self.duration_s

    @property
    def run_s(self) -> float:
        return self.pulse_end_s + AFTER_PULSE_S

    def overrides(self, profile: str = "sim") -> dict[str, dict]:
        """The --set overrides of this cell: the pulse (scenario_player) and the vehicle's motor
        thrust for the sizing thrust-to-weight = 4 T_max / (m g), the same in quad_sim, mpc and target_model."""
        from .mimicry_loop import node_params

        base = node_params(profile, self.scenario)
        thrust = {}
        for node in ("quad_sim", "mpc", "target_model"):  # the target's shield judges by the same quad
            p = base[node]
            thrust[node] = {"max_thrust_per_motor_n": self.thrust_to_weight * p["mass_kg"] * p["gravity_mps2"] / 4.0}
        return {
            "scenario_player": {
                "disturbance_time_s": PULSE_AT_S, "disturbance_duration_s": self.duration_s,
                "disturbance_fraction": self.amplitude,
            },
            **thrust,
        }


# --- one cell's metrics (from a loop run or a graph run alike) ---------------------------------
def flyable_from_s(margin_t_s: np.ndarray, margin: np.ndarray, after_s: float) -> float | None:
    """When the target became flyable for good: the start of the run of mimicry margin > 0 that
    lasts to the end, not before after_s; None if the margin is not positive at the end (or none)."""
    m = np.asarray(margin, dtype=float)
    if m.size == 0 or not m[-1] > 0.0:
        return None
    not_flyable = np.flatnonzero(~(m > 0.0))
    start = margin_t_s[not_flyable[-1] + 1] if not_flyable.size else margin_t_s[0]
    return max(float(start), float(after_s))


def recapture_time_s(t_s: np.ndarray, error_m: np.ndarray, after_s: float, within_m: float = RECAPTURE_WITHIN_M):
    """Seconds from after_s until error_m stays under within_m to the end (0 if it never is at or
    over it from after_s on; None if it is still over it at the end)."""
    idx = np.nonzero(t_s >= after_s - 1e-9)[0]
    if idx.size == 0:
        return None
    outside = np.nonzero(error_m[idx] >= within_m)[0]
    if outside.size == 0:
        return 0.0
    if outside[-1] == idx.size - 1:
        return None
    return float(t_s[idx[outside[-1] + 1]] - after_s)


def verdict(max_error_m: float, final_tilt_rad: float, max_tilt_rad: float, crashed: bool,
            lost_error_m: float = LOST_ERROR_M, tilt_margin_rad: float = TILT_MARGIN_RAD) -> tuple[str, list[str]]:
    """("lost" | "held", the reasons it is lost)."""
    reasons = []
    if crashed:
        reasons.append("crashed")
    if not (max_error_m <= lost_error_m):  # NaN counts as lost
        reasons.append(f"error {max_error_m:.3g} m > {lost_error_m:g} m")
    if not (final_tilt_rad <= max_tilt_rad + tilt_margin_rad):
        reasons.append(f"tilt at the end {math.degrees(final_tilt_rad):.0f} deg > "
                       f"{math.degrees(max_tilt_rad + tilt_margin_rad):.0f} deg")
    return ("lost" if reasons else "held"), reasons


def _finite_or_none(value) -> float | None:
    """A report figure that may be absent (None) or undefined (NaN: nothing to warn of): None then."""
    return None if value is None or not math.isfinite(float(value)) else float(value)


def cell_metrics(data, report: dict, cell: Cell, max_tilt_rad: float, crashed: bool = False,
                 lost_error_m: float = LOST_ERROR_M) -> dict:
    """A cell's row from a run's RunData and its report (q2p_bringup.report), loop or graph."""
    from . import metrics
    from .report import margin_series

    err_t_ns, err = metrics.tracking_error(data.platform, data.target)
    err_t_s, err_m = err_t_ns * 1e-9, np.linalg.norm(err, axis=1)
    x = data.platform.x_ned
    tilt = np.arccos(np.clip(np.cos(x[:, frames.ROLL]) * np.cos(x[:, frames.PITCH]), -1.0, 1.0))  # body z from the vertical
    crashed = bool(crashed or report.get("crashed"))
    max_error = float(report["max_position_error_m"])
    state, reasons = verdict(max_error, float(tilt[-1]), max_tilt_rad, crashed, lost_error_m)
    margin_t_ns, margin = margin_series(data)
    flyable_s = flyable_from_s(margin_t_ns * 1e-9, margin, cell.pulse_end_s)
    return {
        **asdict(cell),
        "max_position_error_m": max_error,
        "altitude_departure_m": float(report["altitude_departure_m"]),
        "saturated_time_s": float(report["saturated_time_s"]),
        "saturation_intervals_s": report["saturation_intervals_s"],
        "recapture_time_s": recapture_time_s(err_t_s, err_m, cell.pulse_end_s),
        "margin_warning_s": _finite_or_none(report.get("margin_warning_time_s")),
        "flyable_from_s": flyable_s,
        "recapture_after_flyable_s": None if flyable_s is None else recapture_time_s(err_t_s, err_m, flyable_s),
        "max_tilt_deg": float(np.degrees(tilt.max())),
        "final_tilt_deg": float(np.degrees(tilt[-1])),
        "chatter_fraction": chatter_fraction(data.motor_values),
        "stood_in_at_end": report.get("stood_in_at_end"),
        "not_standing_in_intervals_s": report.get("not_standing_in_intervals_s"),
        "mpc_rescues": report.get("mpc_rescues"),
        "final_error_m": float(err_m[-1]),
        "reengagements": report.get("target_reengagements", 0),  # the last resort (reengage.py)
        "last_reengage_s": report.get("target_last_reengage_s"),
        # The target's shield, when a --set turns it on (shield.py): ticks it changed the command.
        **{key: report[key] for key in ("shield_interventions", "shield_infeasible") if key in report},
        "crashed": crashed,
        "tracked_within_1m": max_error < TRACKED_WITHIN_M,
        "verdict": state,
        "lost_reasons": reasons,
    }


def chatter_fraction(motor_values) -> float:
    """Bang-bang chatter: the share of control steps at which some motor jumps from
    below CHATTER_LOW to above CHATTER_HIGH or back (q2p_mpc_node.rescue's definition)."""
    from q2p_mpc_node.rescue import chatter_fraction as fraction

    return fraction(motor_values)


# --- the loop side ----------------------------------------------------------------------------
class CellPolicy:
    """The scenario player's policy of the current cell (the loop keeps one policy object)."""

    needs_state = False

    def __init__(self):
        self.schedule = None

    def window(self, t_s, horizon_s, x_ned=None):
        return self.schedule.window(t_s, horizon_s, x_ned)


_WORKER: dict = {}  # per process: thrust-to-weight -> (loop, policy)


def _merged(overrides: dict, extra: dict | None) -> dict:
    out = {node: dict(values) for node, values in overrides.items()}
    for node, values in (extra or {}).items():
        out.setdefault(node, {}).update(values)
    return out


def run_cell(cell: Cell, profile: str = "sim", lost_error_m: float = LOST_ERROR_M, extra: dict | None = None) -> dict:
    """One cell on the in-process loop. The loop of a vehicle is built once per process (its MPC
    compiled or loaded once); each cell gets its policy as the scenario player builds it (trimmed
    on a fresh X8), so a cell equals the same run through the graph."""
    from q2p_target_model.aircraft import load_aircraft

    from q2p_target_model import scenarios

    from .mimicry_loop import MimicryLoop, node_params

    started = time.perf_counter()
    params = node_params(profile, cell.scenario, _merged(cell.overrides(profile), extra))
    # One loop per vehicle and per set of extra overrides (the loop's parameters are fixed when built).
    key = (profile, cell.thrust_to_weight, json.dumps(extra or {}, sort_keys=True))
    if key not in _WORKER:
        policy = CellPolicy()
        _WORKER[key] = (MimicryLoop(params, policy=policy), policy)
    loop, policy = _WORKER[key]
    policy.schedule, _trim = scenarios.build_policy(params["scenario_player"], load_aircraft(params["scenario_player"]["aircraft"]))
    run = loop.run(cell.run_s)
    report = run.report(scenario=cell.scenario, profile=profile, mode="in-process")
    crashed = loop.platform.sim.crashed  # below quad_sim's ground (placed by the loop as by the node)
    row = cell_metrics(run.run_data(), report, cell, loop.config.max_tilt_rad, crashed, lost_error_m)
    row["wall_s"] = time.perf_counter() - started
    return row


def run_cell_in_graph(cell: Cell, out_dir: Path, profile: str = "sim", lost_error_m: float = LOST_ERROR_M,
                      extra: dict | None = None):
    """The same cell through the ROS graph (the launcher, lock-step): (row, launcher result); the
    row from the run's bag, cut at the run's duration as the launcher's report is."""
    from . import launch
    from .mimicry_loop import node_params
    from .report import load_run

    overrides = _merged(cell.overrides(profile), extra)
    res = launch.run(launch.RunOptions(
        profile=profile, scenario=cell.scenario, mode="lockstep", out_dir=Path(out_dir), duration_s=cell.run_s,
        overrides=overrides, plots=False, quiet=True,
    ))
    if res.report is None:
        return None, res
    data = load_run(res.out_dir / "bag", until_ns=int(round(cell.run_s * 1e9)))
    max_tilt = node_params(profile, cell.scenario, overrides)["mpc"]["max_tilt_rad"]
    return cell_metrics(data, res.report, cell, max_tilt, bool(res.report.get("crashed")), lost_error_m), res


def _run_cell_args(args):
    return run_cell(*args)


# --- the sweep --------------------------------------------------------------------------------
def sizing_answer(rows: Sequence[dict], pulses=PAPER_PULSES) -> dict:
    """The paper's sizing question: the smallest thrust-to-weight at which every pulse the paper
    flew (those of `pulses` in the grid) is tracked within 1 m; also the same over the whole grid."""
    def smallest(select) -> float | None:
        by_tw: dict[float, list[dict]] = {}
        for r in rows:
            if select(r):
                by_tw.setdefault(r["thrust_to_weight"], []).append(r)
        ok = [tw for tw, rs in sorted(by_tw.items()) if rs and all(r["tracked_within_1m"] for r in rs)]
        return ok[0] if ok else None

    def is_paper(r, names=None):
        return any(
            r["surface"] == s and math.isclose(r["amplitude"], a) and math.isclose(r["duration_s"], d)
            for name, s, a, d in pulses if names is None or name in names
        )

    flown = [name for name, s, a, d in pulses if any(is_paper(r, (name,)) for r in rows)]
    return {
        "paper_pulses": [dict(zip(("name", "surface", "amplitude", "duration_s"), p, strict=True)) for p in pulses],
        "paper_pulses_in_grid": flown,
        "smallest_thrust_to_weight_paper_pulses_within_1m": smallest(is_paper) if flown else None,
        "per_paper_pulse": {name: smallest(lambda r, n=name: is_paper(r, (n,))) for name in flown},
        "smallest_thrust_to_weight_all_cells_within_1m": smallest(lambda r: True),
    }


def sweep(cells: Sequence[Cell], jobs: int | None = None, profile: str = "sim", progress: bool = True,
          lost_error_m: float = LOST_ERROR_M, extra: dict | None = None) -> list[dict]:
    """The rows of `cells`, in their order, run over `jobs` processes (default: the cores)."""
    from tqdm import tqdm

    jobs = max(1, min(jobs or os.cpu_count() or 1, len(cells)))
    rows: list[dict | None] = [None] * len(cells)
    bar = tqdm(total=len(cells), desc="envelope", unit="cell", disable=not progress, file=sys.stderr)
    if jobs == 1:
        for i, cell in enumerate(cells):
            rows[i] = run_cell(cell, profile, lost_error_m, extra)
            bar.update()
    else:
        import multiprocessing

        # spawn: a fresh interpreter per worker (no forked CasADi/JSBSim state).
        with ProcessPoolExecutor(jobs, mp_context=multiprocessing.get_context("spawn")) as pool:
            futures = {pool.submit(_run_cell_args, (cell, profile, lost_error_m, extra)): i for i, cell in enumerate(cells)}
            for future in as_completed(futures):
                rows[futures[future]] = future.result()
                bar.update()
    bar.close()
    return rows  # type: ignore[return-value]


def result_document(grid: Grid, rows: Sequence[dict], wall_s: float, jobs: int) -> dict:
    lost = [r for r in rows if r["verdict"] == "lost"]
    return {
        "grid": asdict(grid),
        "pulse_at_s": PULSE_AT_S,
        "after_pulse_s": AFTER_PULSE_S,
        "criteria": {
            "recapture_within_m": RECAPTURE_WITHIN_M, "tracked_within_m": TRACKED_WITHIN_M,
            "lost": f"crashed, or max error > {LOST_ERROR_M:g} m, or tilt at the end > the MPC's max_tilt_rad + "
                    f"{math.degrees(TILT_MARGIN_RAD):.0f} deg",
        },
        "notes": [MARGIN_NOTE],
        "cells": list(rows),
        "lost_cells": len(lost),
        "sizing": sizing_answer(rows),
        "wall_s": wall_s,
        "jobs": jobs,
        "cpu_count": os.cpu_count(),
    }


# --- heat maps ----------------------------------------------------------------------------------
def plot_heatmaps(doc: dict, out_dir: Path) -> list[Path]:
    """One PNG per metric and surface: a panel per thrust-to-weight, amplitude (rows) x duration
    (columns), each cell annotated with its value (lost cells marked)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    grid = doc["grid"]
    tws, amps, durs = grid["thrust_to_weight"], grid["amplitudes"], grid["durations_s"]
    paths = []
    for surface in grid["surfaces"]:
        cells = {(r["thrust_to_weight"], r["amplitude"], r["duration_s"]): r for r in doc["cells"] if r["surface"] == surface}
        for metric in METRICS:
            values = np.full((len(tws), len(amps), len(durs)), np.nan)
            for (i, tw), (j, a), (k, d) in ((x, y, z) for x in enumerate(tws) for y in enumerate(amps) for z in enumerate(durs)):
                r = cells.get((tw, a, d))
                if r is not None and r.get(metric) is not None:
                    values[i, j, k] = r[metric]
            finite = values[np.isfinite(values)]
            vmax = float(finite.max()) if finite.size and finite.max() > 0 else 1.0
            fig, axes = plt.subplots(1, len(tws), figsize=(2.0 + 2.6 * len(tws), 3.6), squeeze=False,
                                     sharey=True, layout="constrained")
            for i, tw in enumerate(tws):
                ax = axes[0, i]
                image = ax.imshow(values[i], origin="lower", cmap="viridis", vmin=0.0, vmax=vmax, aspect="auto")
                ax.set_xticks(range(len(durs)), [f"{d:g}" for d in durs])
                ax.set_yticks(range(len(amps)), [f"{100 * a:.0f}" for a in amps])
                ax.set_title(f"T/W {tw:g}")
                ax.set_xlabel("pulse duration [s]")
                if i == 0:
                    ax.set_ylabel(f"{surface} amplitude [%]")
                for j, a in enumerate(amps):
                    for k, d in enumerate(durs):
                        r = cells.get((tw, a, d))
                        v = values[i, j, k]
                        text = "-" if r is None else ("null" if not np.isfinite(v) else f"{v:.2g}")
                        if r is not None and r["verdict"] == "lost":
                            text += "\nLOST"
                        ax.text(k, j, text, ha="center", va="center", fontsize=7,
                                color="white" if not np.isfinite(v) or v < 0.5 * vmax else "black")
            fig.colorbar(image, ax=axes[0, :].tolist(), shrink=0.9, label=metric)
            note = " (null: no error above 1 m)" if metric == "margin_warning_s" else ""
            fig.suptitle(f"{surface} pulses at {doc['pulse_at_s']:g} s: {metric}{note}", fontsize=10)
            path = out_dir / f"{surface}_{metric}.png"
            fig.savefig(path, dpi=110)
            plt.close(fig)
            paths.append(path)
    return paths


# --- command line ---------------------------------------------------------------------------
def default_out_dir() -> Path:
    repo = cfg.source_repo()
    return ((repo / "runs") if repo is not None else Path.cwd() / "runs") / "envelope"


def summary_lines(doc: dict) -> Iterable[str]:
    rows = doc["cells"]
    yield f"envelope: {len(rows)} cells in {doc['wall_s']:.0f} s on {doc['jobs']} workers ({doc['cpu_count']} cores)"
    lost = [r for r in rows if r["verdict"] == "lost"]
    yield f"  lost cells: {len(lost)}" + "".join(
        f"\n    {r['surface']} {100 * r['amplitude']:.0f} % {r['duration_s']:g} s, T/W {r['thrust_to_weight']:g}: "
        f"{'; '.join(r['lost_reasons'])}" for r in lost)
    for tw in doc["grid"]["thrust_to_weight"]:
        at = [r for r in rows if r["thrust_to_weight"] == tw]
        within = sum(r["tracked_within_1m"] for r in at)
        worst = max(r["max_position_error_m"] for r in at)
        not_back = [r for r in at if r["recapture_time_s"] is None]
        beyond = sum(r.get("flyable_from_s") is None for r in not_back)
        yield (f"  T/W {tw:g}: {within}/{len(at)} cells within 1 m, worst error {worst:.3g} m, "
               f"{len(not_back)} not back under 1 m by the end ({beyond} of them with the target not flyable "
               "at the end: mimicry margin <= 0)")
    flyable = [r for r in rows if r.get("flyable_from_s") is not None]
    back = [r["recapture_after_flyable_s"] for r in flyable if r["recapture_after_flyable_s"] is not None]
    if flyable:
        yield (f"  target flyable at the end (margin > 0) in {len(flyable)} cells: back under 1 m in {len(back)}, "
               f"at most {max(back, default=float('nan')):.2f} s after it became flyable for good")
    dropped = [r for r in rows if r.get("stood_in_at_end") is False]
    yield (f"  not standing in at the end (the MPC's online verdict): {len(dropped)}" + "".join(
        f"\n    {r['surface']} {100 * r['amplitude']:.0f} % {r['duration_s']:g} s, T/W {r['thrust_to_weight']:g}: "
        f"error {r['final_error_m']:.3g} m at the end, tilt {r['final_tilt_deg']:.0f} deg" for r in dropped))
    chatter = [r.get("chatter_fraction") for r in rows if r.get("chatter_fraction") is not None]
    if chatter:
        yield f"  chatter (share of steps with a motor jumping 0.05 <-> 0.95): worst {100 * max(chatter):.2g} %"
    s = doc["sizing"]
    for name, tw in s["per_paper_pulse"].items():
        yield f"  {name}: tracked within 1 m from T/W {tw if tw is not None else 'none of the grid'}"
    answer = s["smallest_thrust_to_weight_paper_pulses_within_1m"]
    yield ("  sizing (the paper's question): every pulse the paper flew "
           f"({len(s['paper_pulses_in_grid'])} of {len(s['paper_pulses'])} in this grid) is tracked within 1 m "
           f"from thrust-to-weight {answer if answer is not None else '(none of the grid)'}")
    every = s["smallest_thrust_to_weight_all_cells_within_1m"]
    yield f"  every cell of the grid within 1 m from T/W {every if every is not None else '(none of the grid)'}"
    for note in doc["notes"]:
        yield f"  note: {note}"


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="q2p-envelope", description=__doc__.split("\n\n")[0])
    parser.add_argument("--quick", action="store_true", help=f"a small grid ({len(QUICK_GRID.cells())} cells)")
    parser.add_argument("--jobs", type=int, help="worker processes (default: the cores)")
    parser.add_argument("--out", type=Path, help="default runs/envelope")
    parser.add_argument("--profile", default="sim")
    parser.add_argument("--thrust-to-weight", type=float, nargs="+", metavar="TW", help="a sub-grid: these sizes only")
    parser.add_argument("--amplitudes", type=float, nargs="+", metavar="A", help="a sub-grid: these fractions only")
    parser.add_argument("--durations", type=float, nargs="+", metavar="S", help="a sub-grid: these pulse lengths only")
    parser.add_argument("--surfaces", nargs="+", choices=sorted(SURFACE_SCENARIOS), help="a sub-grid: these surfaces only")
    parser.add_argument("--set", action="append", default=[], metavar="NODE.PARAM=VALUE",
                        help="parameters on top of every cell's (e.g. mpc.reference_governor=false)")
    parser.add_argument("--no-plots", action="store_true")
    parser.add_argument("--no-progress", action="store_true")
    args = parser.parse_args(argv)
    grid = QUICK_GRID if args.quick else FULL_GRID
    grid = Grid(
        tuple(args.thrust_to_weight or grid.thrust_to_weight), tuple(args.amplitudes or grid.amplitudes),
        tuple(args.durations or grid.durations_s), tuple(args.surfaces or grid.surfaces),
    )
    cells = grid.cells()
    out = args.out or default_out_dir()
    out.mkdir(parents=True, exist_ok=True)
    jobs = max(1, min(args.jobs or os.cpu_count() or 1, len(cells)))
    started = time.perf_counter()
    from . import config as cfg
    from .declared import typed_overrides
    from .launch import parse_set

    # The launcher's own checks and conversions: a typo or a value of the wrong type is refused
    # before the sweep starts, and `false` reaches the nodes as a bool, as from q2p-launch --set.
    try:
        extra = typed_overrides(cfg.load_profile(args.profile), parse_set(args.set))
    except cfg.ConfigError as exc:
        parser.exit(2, f"q2p-envelope: {exc}\n")
    rows = sweep(cells, jobs, args.profile, progress=not args.no_progress, extra=extra)
    doc = result_document(grid, rows, time.perf_counter() - started, jobs)
    doc["overrides"] = extra
    from .report import json_safe

    doc = json_safe(doc)  # NaN -> null: strict JSON
    (out / "envelope.json").write_text(json.dumps(doc, indent=1, allow_nan=False) + "\n")
    if not args.no_plots:
        plot_heatmaps(doc, out)
    print("\n".join(summary_lines(doc)))
    print(f"  written: {out / 'envelope.json'}" + ("" if args.no_plots else " and the heat maps beside it"))
    return 1 if doc["lost_cells"] else 0


if __name__ == "__main__":
    raise SystemExit(main())
