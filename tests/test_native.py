"""Building the fused C kernels: cached per version, a compile error reported, not raised."""

import logging

import pytest

from semantic_exploration import native

needs_kernel = pytest.mark.skipif(native.load() is None, reason="no C compiler: the kernels cannot be built")


@needs_kernel
def test_build_is_cached_per_kernel_version(tmp_path, monkeypatch):
    monkeypatch.setenv(native.CACHE_ENV, str(tmp_path))
    first = native.build()
    assert first.parent == tmp_path and first.is_file()
    stamp = first.stat().st_mtime_ns
    assert native.build() == first and first.stat().st_mtime_ns == stamp
    assert not list(tmp_path.glob("*.partial"))


def test_a_compile_error_is_reported(tmp_path, monkeypatch, caplog):
    fake = tmp_path / "cc"
    script = '#!/bin/sh\n[ "$1" = --version ] && { echo fake-cc 1.0; exit 0; }\n'
    fake.write_text(script + "echo 'boom: bad flag' >&2\nexit 1\n")
    fake.chmod(0o755)
    monkeypatch.setenv(native.CACHE_ENV, str(tmp_path / "cache"))
    monkeypatch.setenv("CC", str(fake))
    monkeypatch.setattr(native, "_loaded", {})
    with caplog.at_level(logging.WARNING, logger=native.__name__):
        assert native.load() is None
    assert "boom: bad flag" in caplog.text
    assert not list((tmp_path / "cache").glob("*"))


@needs_kernel
@pytest.mark.skipif(not native._openmp_runtimes(), reason="no OpenMP runtime mapped (no /proc?)")
def test_kernels_run_on_the_openmp_runtime_torch_loaded():
    # One runtime after loading the kernels: theirs is torch's (a second would oversubscribe the cores).
    assert len(native._openmp_runtimes()) == 1


def test_without_an_openmp_runtime_the_kernels_build_for_one_thread(tmp_path, monkeypatch):
    compiler = native._compiler()
    if compiler is None:
        pytest.skip("no C compiler")
    calls = tmp_path / "calls"
    fake = tmp_path / "cc"
    fake.write_text(
        f'#!/bin/sh\necho "$@" >> {calls}\n'
        'for arg in "$@"; do [ "$arg" = -fopenmp ] && { echo "no libgomp here" >&2; exit 1; }; done\n'
        f'exec {compiler} "$@"\n'
    )
    fake.chmod(0o755)
    monkeypatch.setenv(native.CACHE_ENV, str(tmp_path / "cache"))
    monkeypatch.setenv("CC", str(fake))
    library = native.build()
    assert library == native.library_path(str(fake), ("-fopenmp-simd",)) and library.is_file()
    attempts = [line for line in calls.read_text().splitlines() if "--version" not in line]
    assert ["-fopenmp" in a.split() for a in attempts] == [True, False]
