"""make results: docs/results.md from the benchmark outputs under runs/ (the latest run of each).

Every figure in docs/results.md comes from a JSON a benchmark wrote; a section whose JSON is missing
says which command writes it. So a number in the docs is always the latest run's.

    python scripts/write_results.py [--runs runs] [--out docs/results.md] [--readme README.md]

It also writes the headline rows of the latest `make demo` into the README, between its
`<!-- results -->` and `<!-- /results -->` lines (the rest of the README is by hand).
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

HEADER = """# Measured results

Written by `make results` from the benchmarks' outputs (`runs/`); do not edit by hand. The machine's
speed drifts up to 2x within minutes: speeds are given with the speed probe of their run, and
comparisons are made within one run.
"""


def _fmt(value, digits: int = 2) -> str:
    if value is None:
        return "-"
    if isinstance(value, float):
        return f"{value:.{digits}f}"
    return str(value)


def env_speed_section(env_json: Path) -> list[str]:
    lines = ["## The envs' speed (q2p/X8HeadingAltitude-v0)", ""]
    if not env_json.exists():
        return [*lines, f"No run yet: `make bench-env` writes {env_json}.", ""]
    data = json.loads(env_json.read_text())
    lines += [
        f"`make bench-env`: the trim + U(-0.2, 0.2) per step, best and median of the rounds; speed probe "
        f"{_fmt(data.get('speed_probe_ms_start'), 0)} -> {_fmt(data.get('speed_probe_ms_end'), 0)} ms on "
        f"{data.get('cpus')} CPUs (the machine's pace: compare runs by it). Real-time factor: simulated seconds per "
        "wall second, over all copies.",
        "",
    ]
    anchor = data.get("anchor")
    if anchor:
        lines += [
            f"Anchor, in the same rounds: {anchor['env_id']} (PyFlyt {anchor['pyflyt_version']}, "
            f"{anchor['actions']}, agent step {_fmt(anchor['agent_step_period_s'], 4)} s), "
            f"{_fmt(anchor['env_steps_per_s'], 1)} env steps/s, real-time factor {_fmt(anchor['realtime_factor'])}x "
            f"(best) / {_fmt(anchor.get('realtime_factor_median'))}x (median). Ratio to the anchor: the real-time "
            "factor over the anchor's (best over best; median: of the same rounds' ratios).",
            "",
        ]
    else:
        lines += ["No anchor in this run (`make bench-env` measures PyFlyt's fixed-wing env when its venv installs).", ""]
    lines += [
        "| backend | copies | env steps/s (best) | real-time factor (best / median) | ratio to the anchor (best / "
        "median) | CPU per tick [ms] | scaling vs one |",
        "| --- | --- | --- | --- | --- | --- | --- |",
    ]
    for r in data.get("results", []):
        copies = f"{r['copies']} ({r['vector']})" if r.get("vector") else str(r["copies"])
        lines.append(
            f"| {r['backend']} | {copies} | {_fmt(r['env_steps_per_s'], 1)} | {_fmt(r['realtime_factor'])}x / "
            f"{_fmt(r.get('realtime_factor_median'))}x | {_fmt(r.get('ratio_to_anchor'), 3)} / "
            f"{_fmt(r.get('ratio_to_anchor_median'), 3)} | {_fmt(r.get('process_cpu_ms_per_tick_median'))} "
            f"| {_fmt(r.get('scaling_vs_one'))} |")
    return [*lines, ""]


def exploration_section(env_json: Path) -> list[str]:
    lines = ["## Exploring actions on q2p/X8HeadingAltitude-v0, the shield on and off", ""]
    if not env_json.exists():
        return [*lines, f"No run yet: `make bench-env` writes {env_json}.", ""]
    data = json.loads(env_json.read_text())
    ex = data.get("exploration")
    if ex is None:
        return [*lines, f"{env_json} has no exploration cases: `make bench-env` (without --explore-s 0).", ""]
    lines += [
        f"`make bench-env`: core backend, one env, {ex['wall_s_per_case']:g} s of wall time per case after a "
        f"{ex['warmup_s']:g} s warm-up, in {ex['rounds']} rounds alternating the cases' order; 30 s episodes, reset "
        f"as they end. Speed probe {_fmt(data.get('speed_probe_ms_start'), 0)} -> "
        f"{_fmt(data.get('speed_probe_ms_end'), 0)} ms on {data.get('cpus')} CPUs. Actions: gentle = the trim + "
        "N(0, 0.2), normal = N(0, 1) clipped (stable-baselines3's and RLlib's initial policy), uniform = "
        "`action_space.sample()`. Slowdown: the shielded gentle case's speed over the case's, median of the "
        "rounds' ratios. Within tolerance: the share of steps whose every tick tracks within "
        "`tracking_tolerance_m`. CPU per tick: the in-process loop's thread CPU of the target's reference "
        "(the shield's judgement and extra predictions included) and of the MPC's solve.",
        "",
        "| actions | shield | env steps/s | real-time factor | ratio to the anchor | slowdown vs gentle | mean episode [s] | endings "
        "| interventions (steps) | tracking p99 [m] | within tolerance | predictor CPU/tick [ms] | MPC CPU/tick [ms] |",
        "| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |",
    ]
    for r in ex["cases"]:
        cpu = r.get("cpu_ms_per_tick", {})
        endings = ", ".join(f"{k} {v}" for k, v in sorted(r["endings"].items())) or "none ended"
        lines.append(
            f"| {r['actions']} | {'on' if r['shield'] else 'off'} | {_fmt(r['env_steps_per_s'], 1)} "
            f"| {_fmt(r['realtime_factor'])}x | {_fmt(r.get('ratio_to_anchor'), 3)} | {_fmt(r.get('slowdown_vs_gentle'))} | {_fmt(r['mean_episode_s'], 1)} "
            f"| {endings} | {r['shield_interventions']} of {r['steps']} | {_fmt(r['tracking_error_p99_m'], 3)} "
            f"| {100 * r['steps_within_tolerance_fraction']:.1f} % | {_fmt(cpu.get('predictor'))} | {_fmt(cpu.get('mpc'))} |")
    return [*lines, ""]


def demo_section(runs: Path) -> list[str]:
    """The latest `make demo`'s table (runs/demo-<time>/demo.md), each metric beside the paper's."""
    lines = ["## The paper's experiments through the ROS graph (`make demo`)", ""]
    found = sorted(runs.glob("demo-*/demo.md"))
    if not found:
        return [*lines, f"No run yet: `make demo` writes {runs}/demo-<time>/demo.md.", ""]
    body = found[-1].read_text().split("\n")
    body = [ln for ln in body if not ln.startswith("# ")]  # its own title
    return [*lines, "From the latest run's `demo.md`:", *body, ""]


# The demo's rows the README shows: (scenario, metric) as in demo.md.
HEADLINE_ROWS = (
    ("pitch_disturbance", "max position error [m]"),
    ("roll_disturbance", "altitude departure [m]"),
    ("roll_disturbance_paper", "saturated time [s]"),
    ("real_flight", "position MSE x [m^2], 0-60 s"),
    ("real_flight", "position MSE y [m^2], 0-60 s"),
    ("real_flight", "position MSE z [m^2], 0-60 s"),
    ("real_flight", "MPC solve median / p99 [ms]"),
)
README_BEGIN, README_END = "<!-- results -->", "<!-- /results -->"


def readme_headline(runs: Path) -> list[str]:
    """The HEADLINE_ROWS of the latest demo.md, as a table (a line saying how to make one without it)."""
    found = sorted(runs.glob("demo-*/demo.md"))
    if not found:
        return ["No `make demo` run yet: `make results` puts its headline here."]
    rows = {}
    for line in found[-1].read_text().splitlines():
        cells = [c.strip() for c in line.strip().strip("|").split("|")]
        if len(cells) == 5:
            rows[(cells[0], cells[1])] = cells
    table = ["| experiment | metric | q2p | paper |", "| --- | --- | --- | --- |"]
    table += [f"| {r[0]} | {r[1]} | {r[2]} | {r[3]} |" for key in HEADLINE_ROWS if (r := rows.get(key))]
    return [f"From `{found[-1].parent.name}` (`make demo`); every figure: [docs/results.md](docs/results.md).", "",
            *table]


def write_readme_block(readme: Path, lines: list[str]) -> bool:
    """Replaces the README's block between README_BEGIN and README_END; False without the markers."""
    text = readme.read_text()
    if README_BEGIN not in text or README_END not in text:
        return False
    head, rest = text.split(README_BEGIN, 1)
    _old, tail = rest.split(README_END, 1)
    readme.write_text(head + README_BEGIN + "\n" + "\n".join(lines) + "\n" + README_END + tail)
    return True


def episodes_section(bench_dir: Path) -> list[str]:
    lines = ["## Whole episodes with the shield on", ""]
    files = sorted(bench_dir.glob("env-episodes*.json"))
    if not files:
        return [*lines, f"No run yet: `python -m q2p_bench.env --count-episodes 100` writes "
                f"{bench_dir / 'env-episodes.json'}.", ""]
    lines += [
        "`python -m q2p_bench.env --count-episodes N`: q2p/X8HeadingAltitude-v0, core backend, 30 s "
        "episodes, the shield on, N episodes per kind of action.",
        "",
        "| actions | episodes | mean episode [s] | endings | tracking p99 [m] | within tolerance | env steps/s |",
        "| --- | --- | --- | --- | --- | --- | --- |",
    ]
    for path in files:
        for r in json.loads(path.read_text())["cases"]:
            endings = ", ".join(f"{k} {v}" for k, v in sorted(r["endings"].items()))
            lines.append(f"| {r['actions']} | {r['episodes_ended']} | {_fmt(r['mean_episode_s'], 1)} | {endings} "
                         f"| {_fmt(r['tracking_error_p99_m'], 3)} | {100 * r['steps_within_tolerance_fraction']:.2f} % "
                         f"| {_fmt(r['env_steps_per_s'], 1)} |")
    return [*lines, ""]


def mpc_section(mpc_json: Path) -> list[str]:
    """`make bench`: per solver the control step's latency and the tracking, the checks' verdicts."""
    lines = ["## The MPC's solvers on the closed loop (`make bench`)", ""]
    if not mpc_json.exists():
        return [*lines, f"Not run yet: `make bench` writes {mpc_json}.", ""]
    data = json.loads(mpc_json.read_text())
    config, machine = data["config"], data["machine"]
    lines += [
        f"MPC core + platform core, no ROS: N = {config['nodes']}, T = {config['horizon_s']:g} s, "
        f"{len(data['solvers']['rti']['scenarios'])} X8 scenarios of {config['duration_s']:g} s (SLSQP, the paper's "
        f"method, on a {data['solvers']['slsqp'].get('window_steps_per_scenario', '-')}-step window of each). "
        f"Load average {_fmt(machine['load_average_before'][0])} before, {_fmt(machine['load_average_after'][0])} "
        f"after, on {machine['cpus']} CPUs. Step: both RTI phases (wall; CPU: thread time); feedback: state in -> "
        "command out; the first, cold solve of each run is excluded (cold start beside it).",
        "",
        "| solver | step median / p99 / max [ms] | step CPU median / p99 [ms] | feedback median / p99 [ms] "
        "| cold start max [ms] | position RMSE [m] | failed solves | diverged |",
        "| --- | --- | --- | --- | --- | --- | --- | --- |",
    ]
    for name, entry in data["solvers"].items():
        step, cpu, feedback = entry["solve_ms"], entry["solve_cpu_ms"], entry["feedback_ms"]
        diverged = [sc for sc, v in entry["scenarios"].items() if v["diverged"]]
        lines.append(
            f"| {name} | {_fmt(step['median'])} / {_fmt(step['p99'])} / {_fmt(step['max'])} "
            f"| {_fmt(cpu['median'])} / {_fmt(cpu['p99'])} | {_fmt(feedback['median'])} / {_fmt(feedback['p99'])} "
            f"| {_fmt(entry['cold_start_ms']['max'], 1)} | {_fmt(entry['rmse_m'], 3)} "
            f"| {entry['failures']} of {entry['solves']} | {', '.join(diverged) or 'none'} |")
    lines += ["", "| solver | scenario | RMSE [m] | RMSE n / e / d [m] | max error [m] | final error [m] | saturated |",
              "| --- | --- | --- | --- | --- | --- | --- |"]
    for name, entry in data["solvers"].items():
        for sc, v in entry["scenarios"].items():
            axes = " / ".join(_fmt(a, 3) for a in v["rmse_m_per_axis_ned"])
            lines.append(f"| {name} | {sc} | {_fmt(v['rmse_m'], 3)} | {axes} | {_fmt(v['max_error_m'], 3)} "
                         f"| {_fmt(v['final_error_m'], 3)} | {100 * v['saturated_fraction']:.1f} % |")
    lines += ["", f"SLSQP (the paper's, NumPy finite differences) over RTI on identical problems: "
              f"{_fmt(data['slsqp_over_rti_time_ratio'], 0)}x; SLSQP with CasADi's exact gradients over RTI: "
              f"{_fmt(data['slsqp_casadi_exact_over_rti_time_ratio'], 1)}x."]
    if data.get("qp_solvers"):
        lines += ["", "QP solvers under the RTI (climbing turn): " + "; ".join(
            f"{qp} {_fmt(v['solve_ms']['median'])} / {_fmt(v['solve_ms']['p99'])} ms, RMSE {_fmt(v['rmse_m'], 3)} m, "
            f"{v['failures']} failed" for qp, v in data["qp_solvers"].items()) + "."]
    lines += ["", "Checks: " + ", ".join(f"{k} {'PASS' if v else 'FAIL'}" for k, v in data["checks"].items()) + "."]
    return [*lines, ""]


def recapture_section(recapture_json: Path) -> list[str]:
    lines = ["## Recapture from far behind (`python -m q2p_bench.recapture`)", ""]
    if not recapture_json.exists():
        return [*lines, f"Not run yet: `python -m q2p_bench.recapture` writes {recapture_json}.", ""]
    data = json.loads(recapture_json.read_text())
    lines += [
        f"A target flying straight and level at {_fmt(data['target_speed_mps'], 0)} m/s, the quad starting behind it at "
        "the same altitude; mimicry = the in-process loop (the lock-step graph's numbers, the X8 in JSBSim, the quad "
        "at the target's velocity), closed = the MPC's closed loop on a kinematic target (from rest or moving). "
        "Recapture off = the plain leash. Deadline misses: steps over the "
        f"{_fmt(1e3 * data['control_period_s'], 0)} ms tick, the cold first step apart.",
        "",
        "| case | time to 1 m off / on [s] | overshoot on [m] | max tilt on [deg] | rescues off / on | deadline misses off / on |",
        "| --- | --- | --- | --- | --- | --- |",
    ]
    for name, case in data["cases"].items():
        off, on = case.get("recapture_off", {}), case.get("recapture_on", {})
        lines.append(
            f"| {name} | {_fmt(off.get('time_to_1m_s'))} / {_fmt(on.get('time_to_1m_s'))} | {_fmt(on.get('overshoot_m'))} "
            f"| {_fmt(on.get('max_tilt_deg'), 1)} | {off.get('rescues', '-')} / {on.get('rescues', '-')} "
            f"| {_missed(off)} / {_missed(on)} |")
    return [*lines, ""]


def _missed(result: dict) -> str:
    steps = [k for k in result.get("deadline_miss_steps", []) if k != 0]  # step 0: the cold start
    return str(len(steps)) if result else "-"


def realtime_section(realtime_json: Path) -> list[str]:
    """`make bench-realtime`: the benchmark's own table (missed deadlines, latency, tracking per case)."""
    from q2p_bench import realtime

    lines = ["## Real-time graphs, idle and with one core busy (`make bench-realtime`)", ""]
    if not realtime_json.exists():
        return [*lines, f"Not run yet: `make bench-realtime` writes {realtime_json}.", ""]
    data = json.loads(realtime_json.read_text())
    if not data["cases"]:
        return [*lines, f"{realtime_json} has no finished case: `make bench-realtime`.", ""]
    targets = data["targets_under_load"]
    lines += [
        f"Through the launcher, real-time mode, on {data['machine']['cpus']} CPUs"
        f"{'' if data['scheduling'] else ', the OS default scheduling (--no-scheduling)'}; loaded: a CPU-bound "
        "process keeps one core busy. Missed: control periods whose command came late or not at all; longest "
        "carry: the most periods in a row the platform flew its held plan. Target under load: missed below "
        f"{targets['missed_deadlines_percent_below']:g} %, max error below {targets['max_tracking_error_m_below']:g} m, "
        "no divergence.",
        "",
        realtime.table(data["cases"]),
    ]
    return [*lines, ""]


def robust_section(robust_json: Path) -> list[str]:
    """`make bench-robust`: the benchmark's own grid table (steady and max error per plant and reference)."""
    from q2p_bench import robust

    lines = ["## The MPC against plants it does not know (`make bench-robust`)", ""]
    if not robust_json.exists():
        return [*lines, f"Not run yet: `make bench-robust` writes {robust_json}.", ""]
    data = json.loads(robust_json.read_text())
    config = data["config"]
    lines += [
        f"The sim profile's MPC (its model the vehicle's) at {1 / config['control_period_s']:g} Hz against each "
        f"plant, lock-step (deterministic), {config['duration_s']:g} s per run. Steady: RMS of |error| from "
        f"{config['steady_from_s']:g} s (a shorter run: its last 5 s); diverged: error past {config['diverged_m']:g} m. "
        f"Verdict over the grid: {data['diverged_cells']} diverged, {data['failed_solves']} failed solves, the worst "
        f"steady error {_fmt(100 * data['max_steady_error_m'], 1)} cm.",
        "",
        robust.table(data["rows"]),
    ]
    return [*lines, ""]


def envelope_section(runs: Path) -> list[str]:
    """`make envelope`: per sweep under runs/envelope*/, the cells held and tracked per size and surface."""
    lines = ["## The mimicry envelope (`make envelope`)", ""]
    found = sorted(runs.glob("envelope*/envelope.json"))
    if not found:
        return [*lines, f"Not run yet: `make envelope` writes {runs}/envelope/envelope.json.", ""]
    for path in found:
        doc = json.loads(path.read_text())
        sizing = doc["sizing"]
        paper = sizing["smallest_thrust_to_weight_paper_pulses_within_1m"]
        every = sizing["smallest_thrust_to_weight_all_cells_within_1m"]
        extra = f", overrides {json.dumps(doc['overrides'])}" if doc.get("overrides") else ""
        lines += [
            f"### {path.parent.name}", "",
            f"Cells: {len(doc['cells'])} on the in-process loop, pulses at {doc['pulse_at_s']:g} s flown "
            f"{doc['after_pulse_s']:g} s more{extra}; {doc['lost_cells']} lost ({doc['criteria']['lost']}). "
            "Recapture: from the pulse's end until the error stays under "
            f"{doc['criteria']['recapture_within_m']:g} m. Every pulse the paper flew "
            f"({len(sizing['paper_pulses_in_grid'])} of {len(sizing['paper_pulses'])} in this grid) tracked within 1 m "
            f"from thrust-to-weight {paper if paper is not None else '- (none of the grid)'}; every cell from "
            f"{every if every is not None else '- (none of the grid)'}.",
            "",
            "| thrust-to-weight | surface | cells | held | within 1 m | worst max error [m] | worst altitude departure [m] "
            "| worst recapture [s] | not back by the end |",
            "| --- | --- | --- | --- | --- | --- | --- | --- | --- |",
        ]
        for tw in doc["grid"]["thrust_to_weight"]:
            for surface in doc["grid"]["surfaces"]:
                cells = [r for r in doc["cells"] if r["thrust_to_weight"] == tw and r["surface"] == surface]
                if not cells:
                    continue
                recaptures = [r["recapture_time_s"] for r in cells if r["recapture_time_s"] is not None]
                lines.append(
                    f"| {tw:g} | {surface} | {len(cells)} | {sum(r['verdict'] == 'held' for r in cells)} "
                    f"| {sum(r['tracked_within_1m'] for r in cells)} "
                    f"| {_fmt(max(r['max_position_error_m'] for r in cells), 3)} "
                    f"| {_fmt(max(r['altitude_departure_m'] for r in cells), 3)} "
                    f"| {_fmt(max(recaptures, default=None))} | {len(cells) - len(recaptures)} |")
        lines.append("")
    return lines


def graph_lines(runs: list[Path], train_dir: Path) -> list[str]:
    """The trained policies flown through the node graph (eval_policy.py --graph: graph[-waypoints].json):
    per run and profile, the seeds flown and the largest difference of the task return from the core
    env's over the same decisions."""
    lines = []
    for run in runs:
        for path in sorted(run.glob("graph*.json")):
            rows = json.loads(path.read_text())
            parts = []
            for profile in dict.fromkeys(r["profile"] for r in rows):
                mine = [r for r in rows if r["profile"] == profile]
                flown = [r for r in mine if r.get("exit_code") == 0]
                worst = max((r["relative_difference"] for r in flown), default=float("nan"))
                failed = len(mine) - len(flown)
                parts.append(f"{profile}: {len(flown)} of {len(mine)} seeds flown, task return within "
                             f"{100 * worst:.1f} % of the core env's" + (f" ({failed} failed)" if failed else ""))
            lines.append(f"- {run.relative_to(train_dir)} through the graph (`scripts/eval_policy.py "
                         f"{run} --graph N`, {path.name}): " + "; ".join(parts) + ".")
    return [*lines, ""] if lines else []


def training_section(train_dir: Path) -> list[str]:
    """Each training run under runs/train/ (train.json; eval.json or eval-waypoints.json): its learning
    and its evaluation; then each multi-seed training (seeds.json)."""
    import numpy as np

    lines = ["## Training (`make train`, `make eval`)", ""]
    runs = sorted(p.parent for p in train_dir.glob("**/train.json"))
    if not runs:
        return [*lines, f"No run yet: `make train` writes {train_dir}/<time>_<algo>_<task>/.", ""]
    names = ("trained", "autopilot", "trim", "zero", "random")
    lines += [
        "Each run's learning (episode returns, in fifths of its episodes) and its `make eval` "
        "evaluation (mean +- std over its held-out seeded episodes), the baselines beside it; "
        "held: final heading within 10 deg and altitude within 5 m (heading task), all waypoints "
        "reached (waypoints task).",
        "",
        "| run | task | recipe | steps | wall [s] | episodes (mean length [steps]) | return by fifth of training "
        "| " + " | ".join(names) + " | held: trained, autopilot | evaluation episodes lost by the quad |",
        "| " + " | ".join(["---"] * (9 + len(names))) + " |",
    ]
    for run in runs:
        t = json.loads((run / "train.json").read_text())
        task = t.get("task", "heading_altitude")
        curve = t["curve"]
        returns = np.array(curve["returns"])
        lengths = np.diff([0, *curve["steps"]])
        fifths = ", ".join(f"{x.mean():.0f}" for x in np.array_split(returns, 5)) if len(returns) >= 5 else "-"
        recipe = (f"{t['algo']} library defaults" if t.get("library_defaults")
                  else f"{t['algo']}, residual x{t['residual_scale']:g} on the trim, seed {t['seed']}")
        if t.get("held_weight"):
            recipe += f"; training reward + {t['held_weight']:g} x held closeness"
        cells, held, lost = ["-"] * len(names), "-", "-"
        suffix = "" if task == "heading_altitude" else "-waypoints"
        if (run / f"eval{suffix}.json").exists():
            ev = json.loads((run / f"eval{suffix}.json").read_text())["policies"]
            cells = [f"{ev[n]['mean']:.1f} +- {ev[n]['std']:.1f}" if n in ev else "-" for n in names]
            key = "within_tolerance" if task == "heading_altitude" else "success_rate"
            held = ", ".join(f"{ev[n][key]:.0%}" if key in ev.get(n, {}) else "-" for n in ("trained", "autopilot"))
            if all("mimicry_lost" in ev[n] for n in ev):  # an evaluation of an older format has no count
                lost = f"{sum(ev[n]['mimicry_lost'] for n in ev)} of {sum(len(ev[n]['returns']) for n in ev)}"
        wall = t.get("train_wall_s", t.get("train_wall_s_loaded_machine", float("nan")))
        lines.append(f"| {run.relative_to(train_dir)} | {task} | {recipe} | {t['steps_done']} | {wall:.0f} "
                     f"| {len(returns)} ({lengths.mean():.0f}) | {fifths} | {' | '.join(cells)} | {held} | {lost} |")
    lines.append("")
    lines += graph_lines(runs, train_dir)
    for seeds_json in sorted(train_dir.glob("*/seeds.json")):
        sj = json.loads(seeds_json.read_text())
        base = ", ".join(f"{n} {v:.1f}" for n, v in sj["baselines_mean_return"].items())
        finals = ", ".join(f"seed {s}: {v:.1f}" for s, v in zip(sj["seeds"], sj["final_mean_return_of_10"], strict=True))
        lines += [f"Seeds of {seeds_json.parent.name} (`{seeds_json.parent / 'learning_curves.png'}`): mean return of "
                  f"the last 10 training episodes {finals}; on the same episode settings {base}.", ""]
    return lines


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--runs", type=Path, default=Path("runs"))
    parser.add_argument("--out", type=Path, default=Path("docs/results.md"))
    parser.add_argument("--readme", type=Path, default=Path("README.md"))
    args = parser.parse_args(argv)
    bench = args.runs / "bench"
    text = "\n".join([HEADER, *demo_section(args.runs), *mpc_section(bench / "mpc.json"),
                      *robust_section(bench / "robust.json"), *realtime_section(bench / "realtime.json"),
                      *envelope_section(args.runs), *recapture_section(bench / "recapture.json"),
                      *env_speed_section(bench / "env.json"),
                      *exploration_section(bench / "env.json"),
                      *episodes_section(bench), *training_section(args.runs / "train")])
    args.out.write_text(text)
    print(f"written {args.out}")
    if args.readme.exists() and write_readme_block(args.readme, readme_headline(args.runs)):
        print(f"written the headline of {args.readme}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
