"""Instructions per warm real-time-iteration step, counted by callgrind (independent of the load of
a shared machine, unlike wall or CPU time): the RTI closed loop (controller and simulator) on the X8
climbing turn, run for --steps and for --base control steps under valgrind; the difference over
(steps - base) is the cost of one warm step (start-up, build and the cold start cancel out).
Writes runs/bench/mpc_instructions.json.

Usage: python -m q2p_bench.mpc_instructions [--steps 50] [--base 10] [--qp-direct 0|1]
(valgrind needed; each run takes minutes: Python start-up under callgrind is slow)."""

from __future__ import annotations

import argparse
import json
import pickle
import re
import shutil
import subprocess
import sys

from q2p_bench.common import BENCH_DIR

OUT = BENCH_DIR / "mpc_instructions.json"
SCENARIO = BENCH_DIR / "climbing_turn.pkl"


def _child(steps: int, qp_direct: bool) -> None:
    """The measured process: the closed loop from the pickled scenario (JSBSim stays outside)."""
    from q2p_vehicle.params import QuadParams

    from q2p_bench.common import run_scenario

    scenario = pickle.loads(SCENARIO.read_bytes())
    result = run_scenario(QuadParams(), scenario, steps * 0.05, solver="rti", qp_direct=qp_direct)
    print("final_state", json.dumps(result.states_ned[-1].tolist()), "failures", result.failures)


def _scenario_loads() -> bool:
    """The pickled scenario is there and of this layout (one from the old scripts/ names no module now)."""
    try:
        pickle.loads(SCENARIO.read_bytes())
    except (OSError, pickle.UnpicklingError, ImportError, AttributeError):
        return False
    return True


def _instructions(steps: int, qp_direct: bool) -> tuple[int, str]:
    # --trace-children: the venv's python re-executes itself; the largest count is the interpreter.
    cmd = ["valgrind", "--tool=callgrind", "--trace-children=yes", "--callgrind-out-file=/dev/null",
           sys.executable, "-m", "q2p_bench.mpc_instructions", "--child", str(steps), "--qp-direct", str(int(qp_direct))]
    run = subprocess.run(cmd, capture_output=True, text=True, check=True)
    counts = [int(m.replace(",", "")) for m in re.findall(r"I\s+refs:\s+([\d,]+)", run.stderr)]
    final = next((line for line in run.stdout.splitlines() if line.startswith("final_state")), "")
    return max(counts), final


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--steps", type=int, default=50)
    parser.add_argument("--base", type=int, default=10)
    parser.add_argument("--qp-direct", type=int, default=1, help="1: HPIPM's C API, 0: CasADi's conic interface")
    parser.add_argument("--child", type=int, default=None, help=argparse.SUPPRESS)
    args = parser.parse_args(argv)
    if args.child is not None:
        _child(args.child, bool(args.qp_direct))
        return 0
    if shutil.which("valgrind") is None:
        print("valgrind not found", file=sys.stderr)
        return 1
    if args.steps <= args.base:
        parser.error("--steps must exceed --base")
    if not _scenario_loads():
        from q2p_bench.scenarios import x8_scenarios

        SCENARIO.parent.mkdir(parents=True, exist_ok=True)
        SCENARIO.write_bytes(pickle.dumps(next(s for s in x8_scenarios(20.0) if s.name == "climbing_turn")))
    # Build (or find) the compiled problem outside valgrind.
    _child(1, bool(args.qp_direct))
    base, _ = _instructions(args.base, bool(args.qp_direct))
    full, final = _instructions(args.steps, bool(args.qp_direct))
    per_step = (full - base) / (args.steps - args.base)
    report = {"qp_direct": bool(args.qp_direct), "steps": args.steps, "base": args.base,
              "instructions": {"base": base, "steps": full}, "instructions_per_step": per_step, "final": final}
    OUT.parent.mkdir(parents=True, exist_ok=True)
    OUT.write_text(json.dumps(report, indent=2))
    print(f"instructions per warm step: {per_step / 1e6:.2f} M ({args.steps} - {args.base} steps, "
          f"qp_direct={bool(args.qp_direct)}); {final}; wrote {OUT}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
