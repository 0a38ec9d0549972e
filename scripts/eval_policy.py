"""The trained policy's task return beside baselines on the core env, over the same seeded episodes.

    .venv/bin/python scripts/eval_policy.py runs/train/NAME [--episodes 20] [--seed 1000] [--workers 2]
        [--task heading_altitude|waypoints] [--policies trained,autopilot,zero,trim,random] [--flights 3]

Policies: "trained" (the exported policy.onnx through q2p_gym.policy.OnnxPolicy: what the
policy_node flies; skipped when the run has none, or was trained on another task), "autopilot"
(q2p_gym.baselines.AutopilotPolicy: the classical heading/altitude and waypoint autopilot), "zero"
(the zero action: surfaces centred, half throttle), "trim" (the X8's level trim at 18 m/s, held),
"random" (uniform actions, seeded). Each flies held-out episodes seed, seed + 1, ... (training
resets from seed 0 up: the default 1000 is out of its range) of the task's env with
the env settings of the training (train.json; the env's defaults when the directory holds no
training). --task defaults to the training's task (heading_altitude without one).

Writes, beside the model, eval.json (heading task) or eval-waypoints.json (per policy: returns,
mean, std, a 95 % interval of the mean return, final heading and altitude errors, waypoints
reached and success rate where the task has them, the quad's tracking error (max and p99 of the
steps), the steps the shield changed, episodes lost by the quad) and eval.png / eval-waypoints.png
(returns), flights[-waypoints].png (the first --flights episodes of each policy: top view and
altitude, X8 and quad); the episodes flown are kept in eval-episodes[-waypoints].jsonl.

--graph N flies the trained policy on the first N seeds through the node graph as well
(`q2p-launch --policy`: policy_node in the scenario player's slot, each seed's spawn, wind and
targets as the launch's parameters), in each profile of --graph-profiles (sim: lock-step;
rehearsal: real time, MAVLink to the PX4-like vehicle), beside the core env's return over as many
decisions: graph[-waypoints].json.
"""

from __future__ import annotations

import argparse
import functools
import json
import sys
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np

from q2p_gym import TASK_ENV_IDS as ENV_IDS
from q2p_gym import tasks

POLICIES = ("trained", "autopilot", "zero", "trim", "random")
SUFFIX = {"heading_altitude": "", "waypoints": "-waypoints"}  # the heading task keeps the training's file names


@functools.cache
def code_digest() -> str:
    """The code and the profiles an episode runs on: every q2p package the core env steps and the
    config files it reads. A kept episode flown before a change of either is flown again (read
    once per process: every policy's fingerprint has it)."""
    import hashlib

    from q2p_bringup.config import config_dir

    import q2p_bringup
    import q2p_gym
    import q2p_mpc_node
    import q2p_msgs_py
    import q2p_quad_sim
    import q2p_target_model
    import q2p_vehicle
    from q2p_vehicle import compiled

    digest = hashlib.sha256(compiled.source_digest(q2p_gym, q2p_bringup, q2p_target_model, q2p_mpc_node,
                                                   q2p_quad_sim, q2p_vehicle, q2p_msgs_py).encode())
    for path in sorted(config_dir().rglob("*.yaml")):
        digest.update(path.read_bytes())
    return digest.hexdigest()


def fingerprint(name: str, run_dir: Path, env_kwargs: dict, trim) -> str:
    """What an episode of `name` depends on besides its seed: the env's settings, the trim, the
    policy itself (the trained model's bytes, the autopilot's gains) and the code (code_digest), so a
    kept episode of another policy under the same name, or of older code, is flown again, not reused."""
    import hashlib

    parts = [name, json.dumps(env_kwargs, sort_keys=True), json.dumps([float(v) for v in trim]), code_digest()]
    if name == "trained":
        parts.append(hashlib.sha256((run_dir / "policy.onnx").read_bytes()).hexdigest())
    elif name == "autopilot":
        from q2p_target_model.autopilot import AutopilotConfig

        parts.append(repr(AutopilotConfig()))
    return hashlib.sha256("|".join(parts).encode()).hexdigest()[:16]


def _episode(job):
    name, run_dir, task, env_kwargs, seed, trim, keep_track = job
    import gymnasium
    from q2p_gym.baselines import AutopilotPolicy
    from q2p_gym.policy import OnnxPolicy

    import q2p_gym  # noqa: F401

    env = gymnasium.make(ENV_IDS[task], **env_kwargs)
    pol = OnnxPolicy(Path(run_dir) / "policy.onnx") if name == "trained" else None
    pilot = AutopilotPolicy(env) if name == "autopilot" else None
    rng = np.random.default_rng(seed)
    obs, _ = env.reset(seed=seed)
    ret, steps, term, errs, costs, shielded, track = 0.0, 0, False, [], [], 0, []
    while True:
        if name == "trained":
            a = pol.act(obs)
        elif name == "autopilot":
            a = pilot(obs)
        elif name == "zero":
            a = np.zeros(4)
        elif name == "trim":
            a = np.asarray(trim)
        else:
            a = rng.uniform(-1.0, 1.0, 4)
        obs, r, term, trunc, info = env.step(np.asarray(a, dtype=np.float32))
        ret += r
        steps += 1
        errs.append(info["tracking_error_m"])
        costs.append(info["cost"])
        shielded += bool(info["shield_active"])
        if keep_track:  # NED positions [m], the X8's and the quad's
            track.append([*env.unwrapped.x8_state_ned[:3], *info["platform_state_ned"][:3]])
        if term or trunc:
            break
    env.close()
    row = {"policy": name, "task": task, "seed": seed, "return": ret, "steps": steps, "terminated": bool(term),
           "truncated_by": info["truncated_by"], "max_tracking_error_m": float(max(errs)),
           "p99_tracking_error_m": float(np.percentile(errs, 99)), "shield_steps": int(shielded),
           "mean_cost": float(np.mean(costs))}
    if keep_track:
        row["track_ned_m"] = np.round(track, 2).tolist()
    if task == "heading_altitude":
        row["final_heading_error_deg"] = float(np.degrees(abs(info["heading_error_rad"])))
        row["final_altitude_error_m"] = float(abs(info["altitude_error_m"]))
    else:
        row["waypoints_reached"] = int(info["waypoints_reached"])
        row["success"] = bool(info["success"])
    return row


def interval95(x: np.ndarray) -> tuple[float, float]:
    """The 95 % interval of the mean (Student's t; the mean itself for a single episode)."""
    from scipy import stats

    if len(x) < 2:
        return float(x.mean()), float(x.mean())
    half = float(stats.t.ppf(0.975, len(x) - 1) * x.std(ddof=1) / np.sqrt(len(x)))
    return float(x.mean() - half), float(x.mean() + half)


def summary(rs: list[dict], heading_tol_deg: float, altitude_tol_m: float) -> dict:
    returns = np.array([r["return"] for r in rs])
    lo, hi = interval95(returns)
    out = {"returns": returns.tolist(), "mean": float(returns.mean()), "std": float(returns.std()),
           "ci95": [lo, hi], "max_tracking_error_m": float(max(r["max_tracking_error_m"] for r in rs)),
           # The worst episode's 99th percentile of its steps' tracking errors.
           "p99_tracking_error_m": float(max(r["p99_tracking_error_m"] for r in rs)),
           "shield_steps_fraction": float(sum(r["shield_steps"] for r in rs) / sum(r["steps"] for r in rs)),
           "mimicry_lost": int(sum(r["truncated_by"] == "mimicry_lost" for r in rs))}
    if "final_heading_error_deg" in rs[0]:
        h = np.array([r["final_heading_error_deg"] for r in rs])
        z = np.array([r["final_altitude_error_m"] for r in rs])
        out.update({"final_heading_error_deg": h.tolist(), "final_altitude_error_m": z.tolist(),
                    "within_tolerance": float(np.mean((h <= heading_tol_deg) & (z <= altitude_tol_m))),
                    "tolerance": {"heading_deg": heading_tol_deg, "altitude_m": altitude_tol_m}})
    else:
        out.update({"waypoints_reached": [r["waypoints_reached"] for r in rs],
                    "success_rate": float(np.mean([r["success"] for r in rs]))})
    return {**out, "episodes": [{k: v for k, v in r.items() if k != "track_ned_m"} for r in rs]}


def fly(names, run_dir: Path, task: str, env_kwargs: dict, trim, seeds, workers: int = 2, flights: int = 0) -> list[dict]:
    """The episodes of each policy of `names` (or one name) on `seeds`, those already flown taken from
    run_dir's eval-episodes file (same policy, env settings and trim: fingerprint), the rest flown
    over `workers` processes and added to it; the first `flights` seeds keep their tracks."""
    names = [names] if isinstance(names, str) else list(names)
    seeds = list(seeds)
    run_dir.mkdir(parents=True, exist_ok=True)
    cache_path = run_dir / f"eval-episodes{SUFFIX[task]}.jsonl"
    prints = {n: fingerprint(n, run_dir, env_kwargs, trim) for n in names}
    tracked = set(seeds[:flights])
    cached = {}
    if cache_path.exists():
        for line in cache_path.read_text().splitlines():
            row = json.loads(line)
            if row.get("fingerprint") == prints.get(row["policy"]) and (row["seed"] not in tracked or "track_ned_m" in row):
                cached[(row["policy"], row["seed"])] = row
    jobs = [(n, str(run_dir), task, env_kwargs, seed, trim, seed in tracked) for seed in seeds for n in names
            if (n, seed) not in cached]
    with ProcessPoolExecutor(max(1, workers)) as pool, cache_path.open("a") as cache:
        for row in pool.map(_episode, jobs):
            row["fingerprint"] = prints[row["policy"]]
            cache.write(json.dumps(row) + "\n")
            cache.flush()
            cached[(row["policy"], row["seed"])] = row
    return [cached[(n, seed)] for seed in seeds for n in names]


def _graph_targets(task: str, targets: dict) -> dict:
    """The scenario player's parameters of an episode's targets (policy_node's task)."""
    if task == "heading_altitude":
        return {"target_heading_deg": float(np.degrees(targets["heading_rad"])), "target_altitude_m": float(targets["altitude_m"])}
    return {"waypoints_enu_m": [float(v) for v in np.asarray(targets["waypoints_enu_m"]).ravel()]}


def _vehicle_start(spawn: dict) -> dict:
    """The PX4-like vehicle's start parameters at the X8's spawn of an episode (its target_model
    values): the rehearsal's X8 spawns at the vehicle's first odometry (engage_from_platform), which
    otherwise starts where config/rehearsal.yaml puts it, not where the core env's episode does."""
    from q2p_msgs_py import frames

    heading_rad = float(np.radians(spawn["initial_heading_deg"]))
    speed_mps = float(spawn["initial_airspeed_mps"])
    yaw_enu_rad = float(frames.euler_ned_frd_to_enu_flu(0.0, 0.0, heading_rad)[2])
    v_enu = frames.ned_to_enu_vector([speed_mps * np.cos(heading_rad), speed_mps * np.sin(heading_rad), 0.0])
    return {"initial_position_enu_m": [float(c) for c in spawn["initial_position_enu_m"]],
            "initial_yaw_enu_rad": yaw_enu_rad, "initial_velocity_enu_mps": [float(c) for c in v_enu]}


def graph_episode(run_dir: Path, task: str, env_kwargs: dict, seed: int, profile: str, out_dir: Path) -> dict:
    """The trained policy on one seed's episode through the graph of `profile`, and the core env's
    return over the same number of decisions (a decision's reward is scored at the next one)."""
    import shutil

    import gymnasium
    from q2p_gym.backend import merge
    from q2p_gym.policy import OnnxPolicy

    from q2p_bringup import launch

    shutil.rmtree(out_dir, ignore_errors=True)  # a graph run again is flown again
    env = gymnasium.make(ENV_IDS[task], **env_kwargs)
    pol = OnnxPolicy(run_dir / "policy.onnx")
    # The PX4-like vehicle of the rehearsal has no wind: the core episode is flown without it too.
    options = {} if profile == "sim" else {"wind_enu_mps": (0.0, 0.0, 0.0)}
    obs, info = env.reset(seed=seed, options=options)
    base = env.unwrapped
    episode = {node: values for node, values in info["episode"].items() if profile == "sim" or node != "quad_sim"}
    if profile != "sim":  # the X8 engages from the vehicle's first odometry: the vehicle starts at the spawn
        episode["px4_like_vehicle"] = _vehicle_start(info["episode"]["target_model"])
    overrides = merge(merge(env_kwargs.get("overrides", {}), episode),
                      {"scenario_player": _graph_targets(task, base.episode.targets)})
    res = launch.run(launch.RunOptions(
        profile=profile, mode="lockstep" if profile == "sim" else "realtime", out_dir=out_dir,
        duration_s=base.episode_s, policy=run_dir / "policy.onnx", plots=False, quiet=True, overrides=overrides))
    row = {"seed": seed, "profile": profile, "exit_code": res.exit_code, "failure": res.failure}
    if res.exit_code != 0:
        env.close()
        return row
    decisions = int(res.report["policy_decisions"])
    core_return = 0.0
    for _ in range(max(0, decisions - 1)):
        obs, reward, terminated, truncated, _info = env.step(pol.act(obs).astype(np.float32))
        core_return += reward
        if terminated or truncated:
            break
    env.close()
    graph_return = float(res.report["policy_task_return"])
    row.update(decisions=decisions, graph_return=graph_return, core_return=core_return,
               relative_difference=abs(graph_return - core_return) / max(abs(core_return), 1e-9),
               max_position_error_m=res.report.get("max_position_error_m"))
    return row


def plot_flights(path: Path, rows: list[dict], names: list[str]) -> None:
    """Top view (east, north) and altitude against time of the tracked episodes: X8 solid, quad dashed."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(len(names), 2, figsize=(10, 3.2 * len(names)), squeeze=False)
    for (top, alt), name in zip(axes, names, strict=True):
        for row in (r for r in rows if r["policy"] == name and "track_ned_m" in r):
            t = np.asarray(row["track_ned_m"])
            time_s = 0.1 * np.arange(1, len(t) + 1)
            line, = top.plot(t[:, 1], t[:, 0], "-", lw=1.2, label=f"seed {row['seed']}")
            top.plot(t[:, 4], t[:, 3], "--", lw=0.8, color=line.get_color())
            alt.plot(time_s, -t[:, 2], "-", lw=1.2, color=line.get_color())
            alt.plot(time_s, -t[:, 5], "--", lw=0.8, color=line.get_color())
        top.set_title(f"{name}: top view (X8 solid, quad dashed)")
        top.set_xlabel("east [m]")
        top.set_ylabel("north [m]")
        top.set_aspect("equal", adjustable="datalim")
        top.grid(True, alpha=0.3)
        top.legend(fontsize=7)
        alt.set_title(f"{name}: altitude")
        alt.set_xlabel("t [s]")
        alt.set_ylabel("up [m]")
        alt.grid(True, alpha=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("run_dir", type=Path)
    ap.add_argument("--episodes", type=int, default=20)
    ap.add_argument("--flights", type=int, default=3, help="episodes per policy drawn in flights.png")
    ap.add_argument("--graph", type=int, default=0, help="the trained policy on the first N seeds through the graph too")
    ap.add_argument("--graph-profiles", default="sim,rehearsal")
    ap.add_argument("--seed", type=int, default=1000)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--policies", default=",".join(POLICIES))
    ap.add_argument("--task", choices=sorted(ENV_IDS), default=None)
    ap.add_argument("--heading-tol-deg", type=float, default=tasks.HELD_HEADING_DEG,
                    help="heading task: final heading error counted as held")
    ap.add_argument("--altitude-tol-m", type=float, default=tasks.HELD_ALTITUDE_M,
                    help="heading task: final altitude error counted as held")
    args = ap.parse_args(argv)
    train_path = args.run_dir / "train.json"
    train = json.loads(train_path.read_text()) if train_path.exists() else {}
    trained_task = next((t for t, i in ENV_IDS.items() if i == train.get("env_id", ENV_IDS["heading_altitude"])), None)
    task = args.task or trained_task or "heading_altitude"
    env_kwargs = train.get("env_kwargs", {})
    if "trim_action" in train:
        trim = train["trim_action"]
    else:
        import gymnasium
        from q2p_gym.baselines import trim_action

        probe = gymnasium.make(ENV_IDS[task], **env_kwargs)
        trim = trim_action(probe).tolist()
        probe.close()
    names = [n for n in args.policies.split(",") if n]
    unknown = set(names) - set(POLICIES)
    if unknown:
        ap.error(f"unknown policies {sorted(unknown)}: expected some of {POLICIES}")
    if "trained" in names and (not (args.run_dir / "policy.onnx").exists() or task != trained_task):
        names.remove("trained")  # no model, or one of another task: the baselines alone
    # Episodes already flown are kept: the baselines can be scored while the policy still trains.
    seeds = range(args.seed, args.seed + args.episodes)
    rows = fly(names, args.run_dir, task, env_kwargs, trim, seeds, args.workers, args.flights)
    out = {"task": task, "env_kwargs": env_kwargs, "seeds": [args.seed + i for i in range(args.episodes)], "policies": {}}
    for n in names:
        s = summary([r for r in rows if r["policy"] == n], args.heading_tol_deg, args.altitude_tol_m)
        out["policies"][n] = s
        line = (f"{n:9s} return {s['mean']:7.2f} +- {s['std']:5.2f} (95 % of the mean: {s['ci95'][0]:.2f}..{s['ci95'][1]:.2f})"
                f"  tracking error max {s['max_tracking_error_m']:.2f} m, p99 {s['p99_tracking_error_m']:.2f} m"
                f"  shield {s['shield_steps_fraction']:.0%} of steps  lost by the quad {s['mimicry_lost']}")
        if task == "heading_altitude":
            line += (f"  final |heading error| median {np.median(s['final_heading_error_deg']):.1f} deg, |altitude error|"
                     f" median {np.median(s['final_altitude_error_m']):.1f} m, within {args.heading_tol_deg:g} deg and"
                     f" {args.altitude_tol_m:g} m: {s['within_tolerance']:.0%}")
        else:
            line += f"  waypoints reached {s['waypoints_reached']}  success {s['success_rate']:.0%}"
        print(line)
    (args.run_dir / f"eval{SUFFIX[task]}.json").write_text(json.dumps(out, indent=1))

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6, 4))
    for i, n in enumerate(names):
        r = out["policies"][n]["returns"]
        ax.bar(i, np.mean(r), yerr=np.std(r), capsize=4, alpha=0.6)
        ax.plot(np.full(len(r), i), r, "k.")
    ax.set_xticks(range(len(names)), names)
    per_step = "reward per 0.1 s step in [0, 1]" if task == "heading_altitude" else "progress / 10 m + 10 per waypoint"
    ax.set_ylabel(f"episode return ({env_kwargs.get('episode_s', 'default')} s, {per_step})")
    ax.set_title(f"{ENV_IDS[task]}, core backend, seeds {args.seed}..{args.seed + args.episodes - 1}")
    ax.grid(True, axis="y", alpha=0.3)
    fig.tight_layout()
    fig.savefig(args.run_dir / f"eval{SUFFIX[task]}.png", dpi=120)
    plt.close(fig)
    if args.flights:
        plot_flights(args.run_dir / f"flights{SUFFIX[task]}.png", rows, names)
    if args.graph and "trained" in names:
        graph = [graph_episode(args.run_dir, task, env_kwargs, seed, profile,
                               args.run_dir / "graph" / f"{profile}-{seed}")
                 for profile in args.graph_profiles.split(",") for seed in list(seeds)[: args.graph]]
        for g in graph:
            print(f"graph {g['profile']:9s} seed {g['seed']}: " + (
                f"return {g['graph_return']:.2f} vs core {g['core_return']:.2f} over {g['decisions']} decisions "
                f"({g['relative_difference']:.1%})" if g["exit_code"] == 0 else f"failed: {g['failure']}"))
        (args.run_dir / f"graph{SUFFIX[task]}.json").write_text(json.dumps(graph, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
