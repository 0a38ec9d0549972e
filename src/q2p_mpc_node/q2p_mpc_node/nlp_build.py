"""python -m q2p_mpc_node.nlp_build SOURCE LIBRARY LOCK: compile a serialized nlpsol's functions.

The child process of codegen.BackgroundNlpBuild: it generates the C of the NLP's functions
(nlpsol.generate_dependencies, which writes into the working directory: a temporary one here),
compiles it with codegen's compiler and flags, and moves the library into the cache atomically.
It removes SOURCE and LOCK whatever happens.
"""

from __future__ import annotations

import os
import subprocess
import sys
import tempfile
from pathlib import Path

import casadi as ca

from .codegen import CFLAGS, compiler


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
        built = Path(tmp) / library.name
        result = subprocess.run([compiler(), *CFLAGS, f"{tmp}/{name}.c", "-o", str(built), "-lm"],
                                capture_output=True, text=True)
        if result.returncode != 0:
            print(result.stderr[-2000:], file=sys.stderr)
            return result.returncode
        os.replace(built, library)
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
