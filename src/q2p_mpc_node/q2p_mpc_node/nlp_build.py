"""python -m q2p_mpc_node.nlp_build SOURCE LIBRARY LOCK: compile a serialized nlpsol's functions.

The child process of codegen.BackgroundNlpBuild: it generates the C of the NLP's functions
(nlpsol.generate_dependencies, which writes into the working directory: a temporary one here),
compiles it (q2p_vehicle.compiled.compile_into: its compiler and flags, the library moved in atomically).
It removes SOURCE and LOCK whatever happens.
"""

from __future__ import annotations

import os
import sys
import tempfile
from pathlib import Path

import casadi as ca
from q2p_vehicle.compiled import compile_into


def build(source: Path, library: Path) -> int:
    solver = ca.Function.deserialize(source.read_text())
    with tempfile.TemporaryDirectory(dir=library.parent) as tmp:
        name = "nlp_dependencies"
        cwd = os.getcwd()
        os.chdir(tmp)
        try:
            solver.generate_dependencies(f"{name}.c", {"with_header": False})
        finally:
            os.chdir(cwd)
        error = compile_into(Path(tmp) / f"{name}.c", library)
        if error is not None:
            print(error[-2000:], file=sys.stderr)
            return 1
    return 0


def main(argv: list[str]) -> int:
    source, library, lock = (Path(a) for a in argv)
    try:
        return build(source, library)
    finally:
        source.unlink(missing_ok=True)
        lock.unlink(missing_ok=True)


if __name__ == "__main__":
    raise SystemExit(main(sys.argv[1:]))
