"""The repository stands alone: a `git clone` of its committed HEAD, in a folder with nothing beside
it, finds inside itself every file and data path the default configuration names, for every
profile x scenario, as the launcher resolves them for a run (${data_dir} with Q2P_DATA_DIR unset).

The check runs in a child interpreter that imports the clone's own packages (not this tree's), so
config.source_repo() is the clone. Uncommitted changes are not in the clone: commit, then test."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
ALFA = "alfa-carbonz-2018-07-18-15-53-31"

# Runs in the clone. Prints one JSON object: where the clone's config came from, and every path a
# run would read (the parameter files, then each parameter value that names a file or directory).
CHECK = r"""
import json
import tempfile
from pathlib import Path

from q2p_bringup import config as cfg
from q2p_bringup.launch import RunOptions, plan_run

PATH_SUFFIXES = ("_path", "_file", "_dir")
MARKERS = ("${data_dir}", "${config_dir}")

def named_paths(params, prefix=""):
    for key, value in params.items():
        if isinstance(value, dict):
            yield from named_paths(value, f"{prefix}{key}.")
        elif isinstance(value, str) and value and (
            key.endswith(PATH_SUFFIXES) or any(m in value for m in MARKERS)
        ):
            yield f"{prefix}{key}", value

out = {"config_module": cfg.__file__, "config_dir": str(cfg.config_dir()), "data_dir": str(cfg.data_dir()),
       "runs": []}
cfg_dir = cfg.config_dir()
subs = cfg.substitutions(cfg_dir)
for profile_name in cfg.list_profiles(cfg_dir):
    profile = cfg.load_profile(profile_name, cfg_dir)
    for scenario_name in cfg.list_scenarios(cfg_dir):
        scenario = cfg.load_scenario(scenario_name, cfg_dir)
        files = [profile.path, *profile.params_files, scenario.path]
        files += [f for proc in profile.processes for f in proc.params_files]
        # What each node of that run gets, as the launcher plans it (nothing is written or started).
        plan = plan_run(RunOptions(profile=profile_name, scenario=scenario_name,
                                   out_dir=Path(tempfile.mkdtemp()) / "plan"), env={})
        params = plan.params
        names = []
        for node, node_params in params.items():
            for key, value in named_paths(node_params):
                names.append({"node": node, "param": key, "raw": value,
                              "resolved": cfg.substitute(value, subs, f"{node}.{key}")})
        out["runs"].append({"profile": profile_name, "scenario": scenario_name,
                            "files": [str(f) for f in files], "params": names})
# The real flight, as the target model loads it: the shipped (compressed) files are complete.
from q2p_target_model.flight_log import load_flight_log
real = plan_run(RunOptions(profile="sim", scenario="real_flight", out_dir=Path(tempfile.mkdtemp()) / "plan"), env={})
tm = real.params["target_model"]
try:
    log = load_flight_log(cfg.substitute(tm["flight_log_path"], subs, "flight_log_path"), tm["flight_log_format"])
    out["real_flight_log"] = {"samples": int(len(log.time_s)), "duration_s": float(log.duration_s)}
except (OSError, ValueError) as exc:  # reported by the test that needs it, after the path checks
    out["real_flight_log"] = {"error": f"{type(exc).__name__}: {exc}"}
print(json.dumps(out))
"""


def _inside(path: str, root: Path) -> bool:
    return Path(path).resolve().is_relative_to(root.resolve())


@pytest.fixture(scope="module")
def clone(tmp_path_factory) -> Path:
    # The suite runs from a checkout (make test, CI's clone): without one the claim is unchecked.
    assert (REPO / ".git").exists(), f"{REPO} is not a git checkout: the lone-clone check cannot run"
    alone = tmp_path_factory.mktemp("alone")
    dest = alone / "q2p"
    env = {k: v for k, v in os.environ.items() if not k.startswith("GIT_")}
    subprocess.run(["git", "clone", "--quiet", str(REPO), str(dest)], check=True, env=env, timeout=120)
    assert [p.name for p in alone.iterdir()] == ["q2p"]  # nothing beside it
    return dest


@pytest.fixture(scope="module")
def resolved(clone) -> dict:
    env = {k: v for k, v in os.environ.items() if k not in ("Q2P_DATA_DIR", "Q2P_CONFIG_DIR", "PYTHONPATH")}
    # The clone's packages first on the path: they shadow this tree's editable installs.
    env["PYTHONPATH"] = os.pathsep.join(str(p) for p in sorted((clone / "src").glob("q2p_*")))
    # make setup's step that a clone needs beside the venv: its own C helpers, beside its sources.
    built = subprocess.run([sys.executable, "-m", "q2p_native", "build"], cwd=clone, env=env,
                           capture_output=True, text=True, timeout=300)
    assert built.returncode == 0, built.stderr[-3000:]
    proc = subprocess.run(
        [sys.executable, "-c", CHECK], cwd=clone, env=env, capture_output=True, text=True, timeout=300
    )
    assert proc.returncode == 0, proc.stderr[-3000:]
    return json.loads(proc.stdout.strip().splitlines()[-1])


def test_the_clone_resolves_its_own_config_and_data(clone, resolved):
    assert _inside(resolved["config_module"], clone), resolved["config_module"]
    assert Path(resolved["config_dir"]) == (clone / "config").resolve()
    assert Path(resolved["data_dir"]).resolve() == (clone / "data").resolve()


def test_every_path_of_every_run_exists_inside_the_clone(clone, resolved):
    runs = resolved["runs"]
    assert {r["profile"] for r in runs} >= {"sim", "field", "rehearsal"}
    assert {r["scenario"] for r in runs} >= {"pitch_disturbance", "roll_disturbance", "real_flight"}
    missing = []
    for run in runs:
        where = f"{run['profile']} x {run['scenario']}"
        for f in run["files"]:
            if not (_inside(f, clone) and Path(f).is_file()):
                missing.append(f"{where}: parameter file {f}")
        for p in run["params"]:
            if not (_inside(p["resolved"], clone) and Path(p["resolved"]).exists()):
                missing.append(f"{where}: {p['node']}.{p['param']} = {p['raw']!r} -> {p['resolved']}")
    assert not missing, "\n".join(missing)


def test_the_real_flight_log_is_found_and_loads_in_every_profile(clone, resolved):
    """The check has something to check: real_flight names the ALFA log through ${data_dir}."""
    expected = (clone / "data" / ALFA).resolve()
    assert "${data_dir}/" + ALFA in (clone / "config" / "scenarios" / "real_flight.yaml").read_text()
    for profile in ("sim", "field", "rehearsal"):
        run = next(r for r in resolved["runs"] if (r["profile"], r["scenario"]) == (profile, "real_flight"))
        log_paths = [p for p in run["params"] if (p["node"], p["param"]) == ("target_model", "flight_log_path")]
        assert len(log_paths) == 1, run["params"]
        assert Path(log_paths[0]["resolved"]).resolve() == expected
    # The whole 132 s flight at 4 Hz odometry (544 samples), read from the shipped .csv.gz files.
    assert "error" not in resolved["real_flight_log"], resolved["real_flight_log"]
    assert resolved["real_flight_log"]["samples"] == 544
    assert resolved["real_flight_log"]["duration_s"] == pytest.approx(132.0, abs=2.0)


def test_nothing_tracked_names_the_old_sibling_folder(clone):
    """No tracked text (code, tests, config, docs) names the sibling folder where the data and design
    used to be: a user of the repository does not have it."""
    patterns = [".." + "/shared", "/work" + "/shared"]  # split so this file does not match itself
    args = [arg for p in patterns for arg in ("-e", p)]
    proc = subprocess.run(["git", "grep", "-n", "-I", "-F", *args], cwd=clone, capture_output=True, text=True)
    assert proc.returncode == 1, proc.stdout  # git grep: 1 = no match
