"""Every benchmark of q2p_bench imports and answers `--help` as `python -m q2p_bench.NAME` would
(runpy, in this process): a benchmark broken by a change elsewhere fails here, not at its next run.
And nothing in src, scripts or tests edits sys.path: the benchmarks are imported as a package."""

import pkgutil
import re
import runpy
from pathlib import Path

import pytest

import q2p_bench

REPO = Path(__file__).resolve().parents[1]
# Shared code, no command line.
LIBRARIES = {"common", "scenarios"}
MODULES = sorted(m.name for m in pkgutil.iter_modules(q2p_bench.__path__) if m.name not in LIBRARIES)


def test_the_benchmarks_are_found():
    assert {"mpc", "mpc_edge", "robust", "realtime", "env"} <= set(MODULES)


@pytest.mark.parametrize("name", MODULES)
def test_help_exits_0(name, monkeypatch, capsys):
    monkeypatch.setattr("sys.argv", [f"q2p_bench.{name}", "--help"])
    with pytest.raises(SystemExit) as exit_info:
        runpy.run_module(f"q2p_bench.{name}", run_name="__main__", alter_sys=True)
    assert exit_info.value.code in (0, None)
    assert "usage:" in capsys.readouterr().out


@pytest.mark.parametrize("name", sorted(LIBRARIES))
def test_the_shared_modules_import(name):
    __import__(f"q2p_bench.{name}")


def test_no_sys_path_edits():
    pattern = re.compile(r"sys\.path\.(insert|append|extend)|sys\.path\s*[+]?=")
    found = [
        f"{path.relative_to(REPO)}:{n}"
        for top in ("src", "scripts", "tests")
        for path in (REPO / top).rglob("*.py")
        if path != Path(__file__).resolve()
        for n, line in enumerate(path.read_text().splitlines(), 1)
        if pattern.search(line)
    ]
    assert not found
