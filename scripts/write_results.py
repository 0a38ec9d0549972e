"""make results: docs/results.md from the benchmark outputs under runs/ (the latest run of each).

Every figure in docs/results.md comes from a JSON a benchmark wrote; a section whose JSON is missing
says which command writes it. So a number in the docs is always the latest run's.

    python scripts/write_results.py [--runs runs] [--out docs/results.md]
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
        "| actions | shield | env steps/s | real-time factor | slowdown vs gentle | mean episode [s] | endings "
        "| interventions (steps) | tracking p99 [m] | within tolerance | predictor CPU/tick [ms] | MPC CPU/tick [ms] |",
        "| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |",
    ]
    for r in ex["cases"]:
        cpu = r.get("cpu_ms_per_tick", {})
        endings = ", ".join(f"{k} {v}" for k, v in sorted(r["endings"].items())) or "none ended"
        lines.append(
            f"| {r['actions']} | {'on' if r['shield'] else 'off'} | {_fmt(r['env_steps_per_s'], 1)} "
            f"| {_fmt(r['realtime_factor'])}x | {_fmt(r.get('slowdown_vs_gentle'))} | {_fmt(r['mean_episode_s'], 1)} "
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


def training_section(train_dir: Path) -> list[str]:
    """Each training run under runs/train/ (train.json, eval.json): its learning and its evaluation."""
    import numpy as np

    lines = ["## Training (`make train`)", ""]
    runs = sorted(p.parent for p in train_dir.glob("*/train.json"))
    if not runs:
        return [*lines, f"No run yet: `make train` writes {train_dir}/<time>_ppo/.", ""]
    lines += [
        "Each run's learning (episode returns, in fifths of its episodes) and its `eval_policy.py` "
        "evaluation (mean +- std over its held-out seeded episodes), the baselines beside it.",
        "",
        "| run | recipe | steps | wall [s] | episodes (mean length [steps]) | return by fifth of training "
        "| trained | trim | zero | random | evaluation episodes (every policy) lost by the quad |",
        "| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |",
    ]
    for run in runs:
        t = json.loads((run / "train.json").read_text())
        curve = t["curve"]
        returns = np.array(curve["returns"])
        lengths = np.diff([0, *curve["steps"]])
        fifths = ", ".join(f"{x.mean():.0f}" for x in np.array_split(returns, 5)) if len(returns) >= 5 else "-"
        recipe = (f"{t['algo']} library defaults" if t.get("library_defaults")
                  else f"{t['algo']}, residual x{t['residual_scale']:g} on the trim")
        cells = ["-"] * 4
        lost = "-"
        if (run / "eval.json").exists():
            ev = json.loads((run / "eval.json").read_text())["policies"]
            cells = [f"{ev[n]['mean']:.1f} +- {ev[n]['std']:.1f}" if n in ev else "-"
                     for n in ("trained", "trim", "zero", "random")]
            rows = [json.loads(ln) for ln in (run / "eval-episodes.jsonl").read_text().splitlines() if ln.strip()] \
                if (run / "eval-episodes.jsonl").exists() else []
            lost = f"{sum(r['truncated_by'] == 'mimicry_lost' for r in rows)} of {len(rows)}" if rows else "-"
        lines.append(f"| {run.name} | {recipe} | {t['steps_done']} | {t['train_wall_s_loaded_machine']:.0f} "
                     f"| {len(returns)} ({lengths.mean():.0f}) | {fifths} | {' | '.join(cells)} | {lost} |")
    return [*lines, ""]


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--runs", type=Path, default=Path("runs"))
    parser.add_argument("--out", type=Path, default=Path("docs/results.md"))
    args = parser.parse_args(argv)
    bench = args.runs / "bench"
    text = "\n".join([HEADER, *demo_section(args.runs), *exploration_section(bench / "env.json"),
                      *episodes_section(bench), *training_section(args.runs / "train")])
    args.out.write_text(text)
    print(f"written {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
