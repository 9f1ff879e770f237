"""Builds and loads the library's fused C kernels with the system C compiler: every ``*_kernel.c`` of the
package, each beside the module that calls it (the renderer's ``sim/level_kernel.c``, the floor projection's
``mapping/projection_kernel.c``, ...), and the driver that runs them on several threads (``parallel_kernel.c``).
A new kernel needs no edit here: its file's name is its registration.

They are compiled into one shared library, once per version (sources, flags, compiler and CPU), into a
cache directory, and loaded through ctypes (which drops the GIL during a call); without a compiler their
callers keep their torch paths. The library is built with OpenMP and binds to the libgomp torch has already
loaded (same soname), so kernels and torch ops share one pool of threads. The bootstrap builds it ahead
(``python -m semantic_exploration.native``) so no test or node pays the compile.

Each caller declares the ctypes mirror of each struct it passes with ``@native.mirror("CName")``; the kernel
reports the struct's layout (``kernel_layout.h``), and ``load`` checks every mirror against it, raising
``LayoutMismatch`` naming the struct and the field where they differ.
"""

from __future__ import annotations

import ctypes
import functools
import hashlib
import logging
import os
import platform
import shutil
import subprocess
import sys
import tempfile
from _ctypes import CFuncPtr
from collections.abc import Callable
from pathlib import Path
from typing import TypeVar

import torch

_PACKAGE = Path(__file__).parent
SOURCES = tuple(sorted(_PACKAGE.rglob("*_kernel.c")))
"""The kernels' C sources: every ``*_kernel.c`` in the package."""
HEADERS = (_PACKAGE / "kernel_layout.h",)
"""The headers the sources include (part of the library's version)."""
CACHE_ENV = "SEMEXP_KERNEL_CACHE"
"""Environment variable naming the directory the compiled kernels are cached in."""
# Strict IEEE float32 (no contraction into FMAs, no fast-math) so the kernels match the torch paths bit for bit;
# -fno-trapping-math lets GCC if-convert the lanes' selects. -march=native: the library is built on the machine
# that runs it (its CPU is in the cache key). -fopenmp: `omp simd` and the driver's `omp parallel`; where the
# compiler has no OpenMP runtime, -fopenmp-simd keeps the former and the kernels run on the calling thread.
_FLAGS = (
    "-O3", "-march=native", "-std=c11", "-ffp-contract=off", "-fno-math-errno", "-fno-trapping-math",
    "-fPIC", "-shared",
)  # fmt: skip
_THREADING = (("-fopenmp",), ("-fopenmp-simd",))
"""OpenMP flags tried in turn: with the runtime, else SIMD pragmas only."""

_log = logging.getLogger(__name__)
_loaded: dict[str, ctypes.CDLL | None] = {}
"""This process's library under the key "library" (None: it could not be had, warned once): looked up once,
as every kernel call asks for it."""


def cache_dir() -> Path:
    """Where compiled kernels are kept: ``$SEMEXP_KERNEL_CACHE``, else the user's cache directory."""
    if os.environ.get(CACHE_ENV):
        return Path(os.environ[CACHE_ENV])
    base = os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache"
    return Path(base) / "semantic_exploration"


def _compiler() -> str | None:
    for name in (os.environ.get("CC"), "cc", "gcc", "clang"):
        if name and shutil.which(name):
            return shutil.which(name)
    return None


@functools.lru_cache(maxsize=8)
def _version(compiler: str) -> str:
    """The compiler's first --version line (asked once per process: every caller looks the library up)."""
    run = subprocess.run([compiler, "--version"], capture_output=True, text=True, timeout=60)
    return run.stdout.splitlines()[0] if run.stdout else compiler


@functools.lru_cache(maxsize=1)
def _cpu() -> str:
    """The CPU's model and feature flags (what -march=native compiles for)."""
    try:
        info = Path("/proc/cpuinfo").read_text()
    except OSError:
        return platform.machine()
    lines = [line for line in info.splitlines() if line.startswith(("model name", "flags"))]
    return "\n".join(dict.fromkeys(lines)) or platform.machine()


def library_path(compiler: str, threading: tuple[str, ...] = _THREADING[0]) -> Path:
    """The cached library of this version of the kernels built by ``compiler`` with OpenMP flags ``threading``."""
    digest = hashlib.sha256()
    files = (file.read_bytes() for file in (*SOURCES, *HEADERS))
    parts: tuple[bytes | str, ...] = (*files, " ".join(_FLAGS + threading), _version(compiler), _cpu())
    for part in parts:
        part = part.encode() if isinstance(part, str) else part
        digest.update(part)
    return cache_dir() / f"kernels-{digest.hexdigest()[:16]}.so"


def build() -> Path:
    """Compiles the kernels unless this version is cached; returns the library. Raises RuntimeError with
    the compiler's message when it cannot be built."""
    compiler = _compiler()
    if compiler is None:
        raise RuntimeError("no C compiler (cc, gcc or clang) on PATH")
    errors = []
    for threading in _THREADING:
        target = library_path(compiler, threading)
        if target.is_file():
            return target
        try:
            _compile(compiler, threading, target)
            return target
        except RuntimeError as error:
            errors.append(str(error))
    raise RuntimeError("\n".join(errors))


def _compile(compiler: str, threading: tuple[str, ...], target: Path) -> None:
    target.parent.mkdir(parents=True, exist_ok=True)
    # Compile beside the target and rename: concurrent builders never load a half-written library.
    fd, partial = tempfile.mkstemp(suffix=".so.partial", dir=target.parent)
    os.close(fd)
    try:
        command = [compiler, *_FLAGS, *threading, f"-I{_PACKAGE}", "-o", partial, *map(str, SOURCES), "-lm"]
        run = subprocess.run(command, capture_output=True, text=True, timeout=300)
        if run.returncode != 0:
            raise RuntimeError(f"{compiler} {' '.join(threading)} failed on the kernels:\n{run.stderr.strip()}")
        os.replace(partial, target)
    finally:
        if os.path.exists(partial):
            os.unlink(partial)


def load() -> ctypes.CDLL | None:
    """The kernels' library (built on first use), or None with a logged warning when it cannot be had."""
    if "library" in _loaded:
        return _loaded["library"]
    try:
        path = build()
    except (OSError, RuntimeError, subprocess.SubprocessError) as error:
        _log.warning("fused C kernels unavailable, computing with torch ops: %s", error)
        _loaded["library"] = None
        return None
    library = ctypes.CDLL(str(path))
    for name, struct in _mirrors.items():
        check_layout(library, struct, name)
    library.run_ranges.argtypes = [ctypes.c_void_p, ctypes.c_void_p, ctypes.c_int64, ctypes.c_int64, ctypes.c_int32]
    library.run_ranges.restype = None
    _loaded["library"] = library
    runtimes = _openmp_runtimes()
    if len(runtimes) > 1:
        _log.warning("two OpenMP runtimes in this process (%s): kernels and torch ops may oversubscribe the cores",
                     ", ".join(runtimes))  # fmt: skip
    return library


class LayoutMismatch(RuntimeError):
    """A ctypes mirror whose size or fields differ from its kernel struct's."""


class _KernelField(ctypes.Structure):
    """Mirror of ``kernel_layout.h``'s ``KernelField`` (the one struct checked by hand: the check reads it)."""

    _fields_ = [("name", ctypes.c_char_p), ("value", ctypes.c_int64)]


_Struct = TypeVar("_Struct", bound=type[ctypes.Structure])
_mirrors: dict[str, type[ctypes.Structure]] = {}
"""The ctypes mirrors declared so far, by their kernel struct's name."""


def mirror(name: str) -> Callable[[_Struct], _Struct]:
    """Class decorator declaring a ctypes Structure the mirror of the kernels' struct ``name``: ``load`` checks
    it against the kernel's layout (now, if the library is already loaded)."""

    def declare(struct: _Struct) -> _Struct:
        if _mirrors.get(name, struct) is not struct:
            raise ValueError(f"two ctypes mirrors of the kernel struct {name}: {_mirrors[name].__qualname__} "
                             f"and {struct.__qualname__}")  # fmt: skip
        _mirrors[name] = struct
        library = _loaded.get("library")
        if library is not None:
            check_layout(library, struct, name)
        return struct

    return declare


def kernel_layout(library: ctypes.CDLL, name: str) -> tuple[int, list[tuple[str, int]]]:
    """The kernel struct ``name``'s sizeof and (field, offsetof) in declaration order, as the kernel reports
    them. Raises LayoutMismatch when it reports none."""
    try:
        report = getattr(library, f"kernel_layout_{name}")
    except AttributeError:
        raise LayoutMismatch(f"the C kernels report no layout of struct {name} (no kernel_layout_{name})") from None
    report.argtypes = []
    report.restype = ctypes.POINTER(_KernelField)
    entries = report()
    reported = entries[0].name.decode()
    if reported != name:
        raise LayoutMismatch(f"kernel_layout_{name} reports struct {reported}")
    fields, index = [], 1
    while entries[index].name is not None:
        fields.append((entries[index].name.decode(), entries[index].value))
        index += 1
    return entries[0].value, fields


def check_layout(library: ctypes.CDLL, struct: type[ctypes.Structure], name: str) -> None:
    """Raises LayoutMismatch, naming the struct and the first field that differs, unless the ctypes ``struct``
    has the kernel struct ``name``'s fields (names and offsets, in order) and size."""
    size, kernel_fields = kernel_layout(library, name)
    where = f"ctypes mirror {struct.__module__}.{struct.__qualname__} of the kernel struct {name}"
    ours = [(field[0], getattr(struct, field[0]).offset) for field in struct._fields_]
    for index in range(max(len(ours), len(kernel_fields))):
        if index >= len(ours):
            theirs, offset = kernel_fields[index]
            raise LayoutMismatch(f"{where}: lacks field {theirs!r} (offset {offset}), field {index} in C")
        if index >= len(kernel_fields):
            raise LayoutMismatch(f"{where}: has field {ours[index][0]!r} (field {index}), which C lacks")
        if ours[index] != kernel_fields[index]:
            (field, at), (theirs, offset) = ours[index], kernel_fields[index]
            raise LayoutMismatch(f"{where}: field {index} is {field!r} at offset {at}, in C {theirs!r} at offset "
                                 f"{offset}")  # fmt: skip
    if ctypes.sizeof(struct) != size:
        raise LayoutMismatch(f"{where}: size {ctypes.sizeof(struct)} bytes, in C {size}")


def _openmp_runtimes() -> list[str]:
    """Paths of the OpenMP runtimes mapped into this process (Linux; empty elsewhere)."""
    try:
        maps = Path("/proc/self/maps").read_text()
    except OSError:
        return []
    names = ("libgomp", "libomp", "libiomp")
    return sorted({line.split()[-1] for line in maps.splitlines() if any(name in line for name in names)})


def range_function(name: str, struct: type[ctypes.Structure]) -> CFuncPtr | None:
    """The library's ``void name(const struct *call, int64_t begin, int64_t end)`` (a kernel over the items
    begin .. end - 1 of a call), typed for ctypes; None where the library cannot be had."""
    library = load()
    return None if library is None else _typed(library, name, struct)


@functools.cache
def _typed(library: ctypes.CDLL, name: str, struct: type[ctypes.Structure]) -> CFuncPtr:
    function = getattr(library, name)
    function.argtypes = [ctypes.POINTER(struct), ctypes.c_int64, ctypes.c_int64]
    function.restype = None
    return function


def run_ranges(
    function: CFuncPtr, call: ctypes.Structure, total: int, chunks: int, threads: int | None = None
) -> None:
    """A ``range_function`` over items 0 .. total - 1 of ``call`` in ``chunks`` ranges, shared out one at a time
    to the free threads among up to ``threads`` (default: ``chunks``, at most ``torch.get_num_threads()``) of
    torch's OpenMP pool."""
    library = load()
    if library is None:  # a range_function exists only where the library does
        raise RuntimeError("the C kernels are unavailable")
    chunks = max(1, min(chunks, total))
    threads = max(1, min(torch.get_num_threads(), chunks if threads is None else threads))
    library.run_ranges(ctypes.cast(function, ctypes.c_void_p), ctypes.byref(call), total, chunks, threads)


def pointer(tensor: torch.Tensor, ctype: type) -> ctypes._Pointer:
    """A ctypes pointer to the data of a contiguous CPU tensor (the caller keeps the tensor alive)."""
    if not tensor.is_contiguous() or tensor.device.type != "cpu":
        raise ValueError("the C kernels need contiguous CPU tensors")
    return ctypes.cast(tensor.data_ptr(), ctypes.POINTER(ctype))


def main() -> int:
    """Builds the kernels ahead of first use (the bootstrap's step); prints where they lie."""
    try:
        print(f"C kernels: {build()}")
    except RuntimeError as error:
        print(f"C kernels not built (the renderer and projection will use torch ops): {error}", file=sys.stderr)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
