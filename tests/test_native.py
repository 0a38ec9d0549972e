"""q2p_msgs_py.native: C helpers built once into the cache, and every way that can fail."""

from __future__ import annotations

import logging

import pytest

from q2p_msgs_py import native

needs_cc = pytest.mark.skipif(native.compiler() is None, reason="no C compiler on this machine")


@needs_cc
def test_a_helper_is_built_once_and_its_key_follows_its_source(tmp_path):
    source = tmp_path / "twice.c"
    source.write_text("double q2p_twice(double x) { return 2.0 * x; }\n")
    lib = native.build(source, configured_dir=str(tmp_path / "cache"))
    assert lib is not None and lib.parent == tmp_path / "cache"
    stamp = lib.stat().st_mtime_ns
    assert native.build(source, configured_dir=str(tmp_path / "cache")) == lib and lib.stat().st_mtime_ns == stamp
    source.write_text("double q2p_twice(double x) { return x + x; }\n")
    assert native.build(source, configured_dir=str(tmp_path / "cache")) != lib


def test_without_a_compiler_there_is_no_library(tmp_path, monkeypatch):
    monkeypatch.setattr(native, "compiler", lambda: None)
    source = tmp_path / "any.c"
    source.write_text("int q2p_one(void) { return 1; }\n")
    assert native.build(source, configured_dir=str(tmp_path)) is None


@needs_cc
def test_a_source_that_does_not_compile_gives_none_and_says_why(tmp_path, caplog):
    source = tmp_path / "broken.c"
    source.write_text("this is not C\n")
    with caplog.at_level(logging.WARNING, logger="q2p_msgs_py.native"):
        assert native.build(source, configured_dir=str(tmp_path)) is None
    assert "building broken.c failed" in caplog.text and "error" in caplog.text
    assert not list(tmp_path.glob("*.so"))


def test_q2p_native_0_keeps_the_python_paths(monkeypatch):
    monkeypatch.setenv("Q2P_NATIVE", "0")
    assert native.load(native.CSRC / "q2p_wire.c") is None


def test_a_cache_that_cannot_be_written_gives_none_and_says_why(tmp_path, caplog):
    source = tmp_path / "any.c"
    source.write_text("int q2p_one(void) { return 1; }\n")
    blocker = tmp_path / "not_a_dir"
    blocker.write_text("a file where the cache directory would be\n")
    with caplog.at_level(logging.WARNING, logger="q2p_msgs_py.native"):
        assert native.build(source, configured_dir=str(blocker / "cache"), cc="cc") is None
    assert "building any.c into" in caplog.text


@needs_cc
def test_a_cached_file_that_is_no_library_is_not_loaded(tmp_path, monkeypatch, caplog):
    source = tmp_path / "broken_cache.c"
    source.write_text("int q2p_one(void) { return 1; }\n")
    monkeypatch.setenv("Q2P_CACHE_DIR", str(tmp_path / "cache"))
    monkeypatch.setenv("Q2P_NATIVE", "1")
    lib = native.library_for(source, native.HELPER_CFLAGS, ("-lm",))
    lib.parent.mkdir(parents=True)
    lib.write_text("not an ELF file\n")
    with caplog.at_level(logging.WARNING, logger="q2p_msgs_py.native"):
        assert native.load(source) is None
    assert "loading" in caplog.text
