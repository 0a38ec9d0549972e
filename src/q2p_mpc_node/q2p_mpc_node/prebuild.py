"""Warm the compiled-problem cache before a run: `python -m q2p_mpc_node.prebuild [mpc.yaml]`.

Builds the solver of the given mpc_node parameters (a ROS parameter file with an `mpc:` or `/**:`
block, or both, or none for the defaults) so the node's first start does not spend ~20 s in the C
compiler.
No ROS import."""

from __future__ import annotations

import sys
import time

import yaml
from q2p_vehicle.params import QuadParams

from q2p_vehicle import compiled

from .config import MpcConfig
from .solvers import make_solver


def _ros_parameters(path: str) -> dict:
    with open(path) as handle:
        data = yaml.safe_load(handle) or {}
    values: dict = {}
    for key in ("/**", "mpc", "/mpc"):  # the node's own section beats the wildcard (config/sim.yaml)
        block = data.get(key)
        if isinstance(block, dict) and "ros__parameters" in block:
            values.update(block["ros__parameters"] or {})
    return values


def main(argv=None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    values = _ros_parameters(argv[0]) if argv else {}
    config = MpcConfig.from_node_values(values)  # the problem mpc_node builds from these values
    params = QuadParams.from_values(values)
    started = time.perf_counter()
    make_solver(config, params)
    print(f"mpc problem ({config.solver}, N={config.nodes}): {compiled.last_outcome or 'no codegen'} "
          f"in {time.perf_counter() - started:.1f} s, cache {compiled.cache_dir(config.cache_dir)}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
