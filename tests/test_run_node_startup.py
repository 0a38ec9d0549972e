"""run_node: a signal while the node is being built is a clean stop (exit 0, no traceback), also
when a library turns the interruption into its own error on the way out, as pybind11 does with an
exception raised during an extension module's init (onnxruntime's import: "ImportError:
initialization failed"). An error with no signal behind it still propagates."""

from __future__ import annotations

import subprocess
import sys

import pytest

pytestmark = pytest.mark.ros

SCRIPT = """
import os, signal, sys, time
from q2p_runtime.node_utils import run_node

SIGNAL = {signal}

def build_like_an_extension_init():
    # What pybind11 does around a module's init: any Python error set inside it comes back as
    # ImportError, chained.
    try:
        if SIGNAL:
            os.kill(os.getpid(), SIGNAL)
            time.sleep(5)  # the handler runs here
        raise RuntimeError("a real start-up failure")
    except BaseException as exc:
        raise ImportError("initialization failed") from exc

run_node(build_like_an_extension_init, [])
"""


def _run(signal_number: int, env: dict) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-c", SCRIPT.format(signal=signal_number)], capture_output=True, text=True, timeout=60, env=env
    )


@pytest.mark.parametrize("signal_number,name", [(2, "SIGINT"), (15, "SIGTERM")])
def test_a_signal_during_start_up_is_a_clean_stop_even_through_a_library_error(ros_env, signal_number, name):
    done = _run(signal_number, ros_env)
    assert done.returncode == 0, done.stderr
    assert "Traceback" not in done.stderr, done.stderr
    assert f"stopped by {name} while starting" in done.stderr


def test_a_start_up_error_with_no_signal_still_propagates(ros_env):
    done = _run(0, ros_env)
    assert done.returncode == 1
    assert "ImportError: initialization failed" in done.stderr and "a real start-up failure" in done.stderr
