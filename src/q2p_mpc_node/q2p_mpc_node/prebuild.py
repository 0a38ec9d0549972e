"""Warm the compiled-problem cache before a run:
`python -m q2p_mpc_node.prebuild [params.yaml ...]`.

Builds the solver mpc_node builds from these ROS parameter files, given in the order of the node's
`--params-file` arguments and resolved as rcl does (the `/**` and `mpc` sections; none: the
defaults), so the node's first start does not spend ~20 s in the C compiler. No ROS import."""

from __future__ import annotations

import sys
import time

from q2p_runtime.param_files import node_params
from q2p_vehicle.params import QuadParams

from q2p_vehicle import compiled

from .config import NODE_NAME, MpcConfig
from .solvers import make_solver


def main(argv=None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    values = node_params(argv, NODE_NAME)
    config = MpcConfig.from_node_values(values)  # the problem mpc_node builds from these values
    params = QuadParams.from_values(values)
    started = time.perf_counter()
    make_solver(config, params)
    print(f"mpc problem ({config.solver}, N={config.nodes}): {compiled.last_outcome or 'no codegen'} "
          f"in {time.perf_counter() - started:.1f} s, cache {compiled.cache_dir(config.cache_dir)}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
