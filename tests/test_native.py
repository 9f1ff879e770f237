"""Building the fused C kernels: cached per version, a compile error reported, not raised; every ctypes mirror
of a kernel struct checked against the kernel's layout when the library loads."""

import ctypes
import importlib
import logging
from pathlib import Path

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


# The kernels' structs and the modules whose ctypes mirrors declare them.
MIRRORED = {
    "MapUpdate": "semantic_exploration.mapping.maps",
    "Crops": "semantic_exploration.mapping.crops",
    "CropsGrad": "semantic_exploration.mapping.crops",
    "Projection": "semantic_exploration.mapping.projection",
    "SampleGrad": "semantic_exploration.mapping.projection",
    "Scene": "semantic_exploration.sim.render",
    "Batch": "semantic_exploration.sim.render",
    "RenderCall": "semantic_exploration.sim.render",
}


def _map_update_fields() -> list[tuple]:
    from semantic_exploration.mapping.maps import _MapUpdate

    return list(_MapUpdate._fields_)


def _without_free_threshold(fields: list[tuple]) -> list[tuple]:
    return [field for field in fields if field[0] != "free_threshold"]


def _row0_col0_swapped(fields: list[tuple]) -> list[tuple]:
    # Same type, same offsets: only the names tell the swap.
    names = [field[0] for field in fields]
    i, j = names.index("row0"), names.index("col0")
    fields[i], fields[j] = fields[j], fields[i]
    return fields


def _window_as_int32(fields: list[tuple]) -> list[tuple]:
    return [("window", ctypes.c_int32) if name == "window" else (name, kind) for name, kind in fields]


def _extra_trailing_field(fields: list[tuple]) -> list[tuple]:
    return [*fields, ("batch", ctypes.c_int64)]


@needs_kernel
@pytest.mark.parametrize("name", sorted(MIRRORED))
def test_every_ctypes_mirror_matches_its_kernel_struct(name):
    importlib.import_module(MIRRORED[name])
    assert native._mirrors[name].__module__ == MIRRORED[name]
    native.check_layout(native.load(), native._mirrors[name], name)


@needs_kernel
@pytest.mark.parametrize(
    ("corrupt", "message"),
    [
        (
            _without_free_threshold,
            r"MapUpdate: field 2 is 'evidence_gain' at offset 16, in C 'free_threshold' at offset 16",
        ),
        (_row0_col0_swapped, r"MapUpdate: field 9 is 'col0' at offset 64, in C 'row0' at offset 64"),
        (_window_as_int32, r"MapUpdate: field 2 is 'free_threshold' at offset 12, in C 'free_threshold' at offset 16"),
        (_extra_trailing_field, r"MapUpdate: has field 'batch' \(field 12\), which C lacks"),
    ],
    ids=["missing", "reordered", "wrong-type", "extra"],
)
def test_a_wrong_mirror_is_named_with_the_field_that_differs(corrupt, message):
    wrong = type("WrongMapUpdate", (ctypes.Structure,), {"_fields_": corrupt(_map_update_fields())})
    with pytest.raises(native.LayoutMismatch, match=message):
        native.check_layout(native.load(), wrong, "MapUpdate")


@needs_kernel
def test_a_mirror_lacking_the_last_fields_is_caught():
    fields = _map_update_fields()[:-2]
    wrong = type("ShortMapUpdate", (ctypes.Structure,), {"_fields_": fields})
    with pytest.raises(native.LayoutMismatch, match=r"MapUpdate: lacks field 'col0' \(offset 72\), field 10 in C"):
        native.check_layout(native.load(), wrong, "MapUpdate")


@needs_kernel
def test_loading_checks_every_declared_mirror(monkeypatch):
    wrong = type("WrongMapUpdate", (ctypes.Structure,), {"_fields_": _without_free_threshold(_map_update_fields())})
    monkeypatch.setattr(native, "_mirrors", {"MapUpdate": wrong})
    monkeypatch.setattr(native, "_loaded", {})
    with pytest.raises(native.LayoutMismatch, match="WrongMapUpdate of the kernel struct MapUpdate"):
        native.load()


@needs_kernel
def test_a_mirror_declared_after_loading_is_checked_at_once(monkeypatch):
    native.load()
    monkeypatch.setattr(native, "_mirrors", {})
    with pytest.raises(native.LayoutMismatch, match=r"kernel struct Crops: lacks field 'size_cols' \(offset 8\)"):
        native.mirror("Crops")(type("Crops32", (ctypes.Structure,), {"_fields_": [("size_rows", ctypes.c_int32)]}))


@needs_kernel
def test_a_struct_the_kernels_do_not_report_is_an_error():
    fields = [("size", ctypes.c_int64)]
    with pytest.raises(native.LayoutMismatch, match=r"report no layout of struct Missing \(no kernel_layout_Missing\)"):
        native.check_layout(native.load(), type("Missing", (ctypes.Structure,), {"_fields_": fields}), "Missing")


def test_every_kernel_source_is_built():
    package = Path(native.__file__).parent
    assert set(native.SOURCES) == set(package.rglob("*_kernel.c"))
    assert {"level_kernel.c", "maps_kernel.c", "frontier_kernel.c", "parallel_kernel.c"} <= {
        source.name for source in native.SOURCES
    }
