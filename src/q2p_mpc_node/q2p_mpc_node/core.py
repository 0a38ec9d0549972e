"""The mpc node's behaviour without ROS: MpcCore, built from one MpcConfig and the MPC's vehicle
(QuadParams). Inputs in (the reference and the odometry, held in an InputLatch), solve for a time,
its typed per-solve status out. The node adds the middleware (lock-step ticks, the real-time
schedule, publishing); the in-process loop (q2p_bringup.mimicry_loop) and the gym fly the same core."""

from __future__ import annotations

from q2p_vehicle.params import QuadParams

from .closed_loop import solve_at
from .config import MpcConfig
from .guard import SafeController
from .inputs import InputLatch
from .margin import MarginMonitor, solve_status
from .solvers import make_solver


class MpcCore:
    def __init__(self, config: MpcConfig, params: QuadParams, realtime: bool = False):
        """realtime: on the wall clock (a divergence restarts the solver cold, rescue.py)."""
        self.config, self.params = config, params
        self.controller = SafeController(make_solver(config, params, realtime=realtime))
        self.margin = MarginMonitor(params, config)  # the mimicry margin of each solve
        self.inputs = InputLatch()
        self.reset()

    def reset(self) -> None:
        """A fresh episode: the controller cold, its counts zero, no inputs (the solver keeps its
        built functions)."""
        self.controller.reset()
        self.controller.clear_counts()
        self.inputs = InputLatch()

    def solve(self, t_ns: int):
        """The plan for t_ns from the held inputs (closed_loop.solve_at): the feedback phase. The
        caller sends its command, then calls prepare() (or the next solve prepares first: the
        same numbers, a longer latency)."""
        if self.inputs.reference_held is None or self.inputs.odometry_held is None:
            raise RuntimeError("MpcCore.solve: a reference and an odometry must be held first")
        return solve_at(self.controller, self.inputs, t_ns)

    def prepare(self) -> None:
        self.controller.prepare()

    def status(self, t_ns: int, solution) -> dict:
        """The status values of this solve (margin.solve_status: the margin, the stand-in, the
        RTI's rescues, the governor, the disturbance estimate), after the command is out."""
        return solve_status(self.margin, self.controller, self.inputs, t_ns, solution)
