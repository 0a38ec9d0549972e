"""node_utils.end_process: the process ends at once with its code, and nothing it wrote is lost,
Python's buffered streams and C's stdio (a solver's printf) alike, though no finalisation runs."""

import os
import subprocess
import sys

SCRIPT = """
import ctypes, sys
from q2p_runtime.node_utils import end_process
ctypes.CDLL(None).printf(b"from C;")
print("from Python stdout;", end="")
print("from Python stderr", end="", file=sys.stderr)
end_process(3)
print("never")
"""


def test_end_process_exits_with_its_code_and_flushes_every_stream():
    # Pipes, not a terminal, and buffered (PYTHONUNBUFFERED unbuffers C's stdio too): the case a
    # node's log file is.
    env = {k: v for k, v in os.environ.items() if k != "PYTHONUNBUFFERED"}
    done = subprocess.run([sys.executable, "-c", SCRIPT], capture_output=True, text=True, timeout=60, env=env)
    assert done.returncode == 3
    assert sorted(done.stdout.split(";")) == ["", "from C", "from Python stdout"]
    assert done.stderr == "from Python stderr"
