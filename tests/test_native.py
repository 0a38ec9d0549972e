"""q2p_native: the fixed C helpers are built at setup (`python -m q2p_native build`, which make
setup runs), only loaded at import, and every way that can fail says what to do."""

from __future__ import annotations

import ctypes
import os
import subprocess
import sys

import numpy as np
import pytest

import q2p_native as native
from q2p_msgs_py import native_helpers


def _build_command(*args: str, **env: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "q2p_native", "build", *args], capture_output=True,
                          text=True, env={**os.environ, **env}, timeout=120)


@pytest.fixture
def fake_package(tmp_path, monkeypatch):
    """An importable package q2p_fake_native with a csrc directory, for helpers of a test's own."""
    package = tmp_path / "pkgs" / "q2p_fake_native"
    (package / "csrc").mkdir(parents=True)
    (package / "__init__.py").write_text("")
    monkeypatch.syspath_prepend(str(tmp_path / "pkgs"))
    return package


def test_every_fixed_helper_of_the_workspace_is_built_and_loads():
    """What make setup leaves behind: one library per helper, beside its source, loadable."""
    names = {h.source_path.name for h in native.helpers()}
    assert names == {"q2p_wire.c", "q2p_jsbsim_state.c", "q2p_hpipm.c"}
    for helper in native.helpers():
        lib = helper.library()
        assert lib.exists() and lib.parent == helper.source_path.parent / native.BUILD_DIR_NAME
        assert isinstance(native.load(helper), ctypes.CDLL)


def test_the_build_command_compiles_every_helper_of_every_package(tmp_path):
    result = _build_command("--into", str(tmp_path))
    assert result.returncode == 0, result.stderr
    built = sorted(tmp_path.glob("*.so"))
    assert built == sorted(h.library(tmp_path) for h in native.helpers())
    wire = ctypes.CDLL(str(native_helpers.WIRE.library(tmp_path)))
    wire.q2p_wire_from_states.argtypes = [ctypes.c_int, native.F64_ARRAY, native.F64_ARRAY]
    out = np.empty((1, 13))
    wire.q2p_wire_from_states(1, np.arange(12.0).reshape(1, 12), out)
    np.testing.assert_array_equal(out[0, :3], [1.0, 0.0, -2.0])  # north, east, down -> east, north, up


def test_without_a_compiler_the_build_fails_naming_cc(tmp_path):
    result = _build_command("--into", str(tmp_path), CC="/nonexistent")
    assert result.returncode == 1
    assert "CC='/nonexistent'" in result.stderr and "not found" in result.stderr
    assert not list(tmp_path.iterdir())
    # And with no CC and no gcc or cc on PATH.
    empty = tmp_path / "empty_path"
    empty.mkdir()
    env = {k: v for k, v in os.environ.items() if k != "CC"}
    result = subprocess.run([sys.executable, "-m", "q2p_native", "build", "--into", str(tmp_path / "out")],
                            capture_output=True, text=True, env={**env, "PATH": str(empty)}, timeout=120)
    assert result.returncode == 1
    assert "no C compiler" in result.stderr and "gcc" in result.stderr and "set CC" in result.stderr


def test_a_missing_library_raises_saying_run_make_setup():
    unbuilt = native.Helper("q2p_msgs_py", "csrc/q2p_wire.c", key="a key no build used")
    assert not unbuilt.library().exists()
    with pytest.raises(native.NotBuilt) as missing:
        native.load(unbuilt)
    message = str(missing.value)
    assert "make setup" in message and str(unbuilt.library()) in message and native.BUILD_COMMAND in message


def test_a_helper_is_keyed_by_its_source_and_a_rebuild_replaces_the_old_library(fake_package, tmp_path):
    source = fake_package / "csrc" / "twice.c"
    source.write_text("double q2p_twice(double x) { return 2.0 * x; }\n")
    helper = native.Helper("q2p_fake_native", "csrc/twice.c")
    lib = native.build(helper)
    assert lib == helper.library() and lib.parent == fake_package / "csrc" / native.BUILD_DIR_NAME
    twice = native.load(helper).q2p_twice
    twice.argtypes, twice.restype = [ctypes.c_double], ctypes.c_double
    assert twice(1.5) == 3.0
    source.write_text("double q2p_twice(double x) { return x + x; }\n")
    assert helper.library() != lib
    with pytest.raises(native.NotBuilt):  # a changed source never loads the old build
        native.load(helper)
    assert native.build(helper) == helper.library() and not lib.exists()


def test_a_source_that_does_not_compile_fails_with_the_compiler_output(fake_package, tmp_path):
    (fake_package / "csrc" / "broken.c").write_text("this is not C\n")
    with pytest.raises(native.BuildError) as failed:
        native.build(native.Helper("q2p_fake_native", "csrc/broken.c"), root=tmp_path / "out")
    assert "broken.c failed" in str(failed.value) and "error" in str(failed.value)
    assert not list((tmp_path / "out").glob("*.so"))


def test_a_file_that_is_no_library_is_refused_saying_run_make_setup(fake_package):
    (fake_package / "csrc" / "one.c").write_text("int q2p_one(void) { return 1; }\n")
    helper = native.Helper("q2p_fake_native", "csrc/one.c")
    helper.library().parent.mkdir()
    helper.library().write_text("not an ELF file\n")
    with pytest.raises(native.NotBuilt) as refused:
        native.load(helper)
    assert "does not load" in str(refused.value) and "make setup" in str(refused.value)


def test_pointers_and_arguments_take_only_the_buffer_type_they_name():
    values = np.arange(3.0)
    read_only = np.arange(3.0)
    read_only.flags.writeable = False
    for make in (native.pointer, native.argument):
        assert make(values)[2] == 2.0 and make(read_only)[1] == 1.0
        assert make(np.arange(3, dtype=np.int32), native.I32_POINTER)[2] == 2
        for wrong in (np.zeros(3, dtype=np.float32), np.zeros((3, 2))[:, 0], [0.0, 1.0]):
            with pytest.raises(TypeError):
                make(wrong)
    native.argument(values)[0] = 7.0  # the same memory, not a copy
    assert values[0] == 7.0
