"""Builds and loads the renderer's fused C kernel (``level_kernel.c``) with the system C compiler.

The shared library is compiled once per kernel version (source, flags and compiler) into a cache
directory and loaded through ctypes; without a compiler the renderer keeps its torch path. The bootstrap
builds it ahead (``python -m semantic_exploration.sim.native``) so no test or node pays the compile.
"""

from __future__ import annotations

import ctypes
import functools
import hashlib
import logging
import math
import os
import platform
import shutil
import subprocess
import sys
import tempfile
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import torch

SOURCE = Path(__file__).with_name("level_kernel.c")
"""The kernel's C source."""
CACHE_ENV = "SEMEXP_KERNEL_CACHE"
"""Environment variable naming the directory the compiled kernel is cached in."""
# Strict IEEE float32 (no contraction into FMAs, no fast-math) so the kernel matches the torch path bit for bit;
# -fno-trapping-math lets GCC if-convert the lanes' selects and -fopenmp-simd honours `omp simd` (no OpenMP
# runtime). -march=native: the library is built on the machine that runs it (its CPU is in the cache key).
_FLAGS = (
    "-O3", "-march=native", "-std=c11", "-ffp-contract=off", "-fno-math-errno", "-fno-trapping-math",
    "-fopenmp-simd", "-fPIC", "-shared",
)  # fmt: skip

_log = logging.getLogger(__name__)
_loaded: dict[Path, ctypes.CDLL | None] = {}

_f32, _f64, _i32, _i64 = ctypes.c_float, ctypes.c_double, ctypes.c_int32, ctypes.c_int64
_pf32, _pi32, _pi64, _pu8 = (ctypes.POINTER(t) for t in (_f32, _i32, _i64, ctypes.c_uint8))


class Scene(ctypes.Structure):
    """Mirror of the kernel's ``Scene``: camera, grid and the renderer's lookup tables."""

    _fields_ = [
        *((name, _i32) for name in ("width", "height", "rows", "cols", "texture_bits", "mip_levels")),
        *(
            (name, _f32)
            for name in (
                "fx", "cy", "mount_height", "max_depth", "inv_cell", "key_scale", "key_unit", "texel_scale",
                "face_footprint", "depth_falloff",
            )
        ),
        ("window", _f64),
        ("max_depth_loop", _f64),
        ("key_depth_mask", _i64),
        ("key_depth_shift", _i64),
        ("cell_height", _pf32),
        ("cell_plane", _pf32),
        ("cell_light", _pf32),
        ("hid_state", _pi32),
        ("band_lo", _pf32),
        ("band_hi", _pf32),
        ("state_brightness", _pf32),
        ("state_label", _pu8),
        ("state_material", _pu8),
        ("state_surface", _pu8),
        ("state_mip", _pi32),
        ("mip_offsets", _pi32),
        ("atlas", _pi32),
        ("inv_row_slope", _pf32),
        ("neg_row_slope", _pf32),
        ("top_footprint", _pf32),
        ("sentinel_row", _pi64),
    ]  # fmt: skip


class Batch(ctypes.Structure):
    """Mirror of the kernel's ``Batch``: one render call's rays and output images."""

    _fields_ = [
        ("rays", _i64),
        ("family_x", _pf32),
        ("family_y", _pf32),
        ("ray_base", _pi64),
        ("ray_sentinel", _pi64),
        ("px", _pf32),
        ("py", _pf32),
        ("dir_x", _pf32),
        ("dir_y", _pf32),
        ("exposure", _pf32),
        ("noise", _pf32),
        ("noise_start", _pi64),
        ("rgb", _pu8),
        ("labels", _pu8),
        ("material", _pu8),
        ("surface", _pu8),
        ("depth", _pf32),
    ]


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
    """The compiler's first --version line (asked once per process: every renderer looks its kernel up)."""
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


def library_path(compiler: str) -> Path:
    """The cached library of this kernel version built by ``compiler``."""
    digest = hashlib.sha256()
    for part in (SOURCE.read_bytes(), " ".join(_FLAGS).encode(), _version(compiler).encode(), _cpu().encode()):
        digest.update(part)
    return cache_dir() / f"level_kernel-{digest.hexdigest()[:16]}.so"


def build() -> Path:
    """Compiles the kernel unless this version is cached; returns the library. Raises RuntimeError with
    the compiler's message when it cannot be built."""
    compiler = _compiler()
    if compiler is None:
        raise RuntimeError("no C compiler (cc, gcc or clang) on PATH")
    target = library_path(compiler)
    if target.is_file():
        return target
    target.parent.mkdir(parents=True, exist_ok=True)
    # Compile beside the target and rename: concurrent builders never load a half-written library.
    fd, partial = tempfile.mkstemp(suffix=".so.partial", dir=target.parent)
    os.close(fd)
    try:
        run = subprocess.run(
            [compiler, *_FLAGS, "-o", partial, str(SOURCE), "-lm"], capture_output=True, text=True, timeout=300
        )
        if run.returncode != 0:
            raise RuntimeError(f"{compiler} failed on {SOURCE.name}:\n{run.stderr.strip()}")
        os.replace(partial, target)
    finally:
        if os.path.exists(partial):
            os.unlink(partial)
    return target


def load() -> ctypes.CDLL | None:
    """The kernel library (built on first use), or None with a logged warning when it cannot be had."""
    try:
        path = build()
    except (OSError, RuntimeError, subprocess.SubprocessError) as error:
        if SOURCE not in _loaded:
            _log.warning("fused render kernel unavailable, rendering with torch ops: %s", error)
        _loaded[SOURCE] = None
        return None
    if path not in _loaded:
        library = ctypes.CDLL(str(path))
        library.render_columns.argtypes = [ctypes.POINTER(Scene), ctypes.POINTER(Batch), _i64, _i64]
        library.render_columns.restype = None
        _loaded[path] = library
    return _loaded[path]


def pointer(tensor: torch.Tensor, ctype: type) -> ctypes._Pointer:
    """A ctypes pointer to the data of a contiguous CPU tensor (the caller keeps the tensor alive)."""
    if not tensor.is_contiguous() or tensor.device.type != "cpu":
        raise ValueError("the render kernel needs contiguous CPU tensors")
    return ctypes.cast(tensor.data_ptr(), ctypes.POINTER(ctype))


_pool: tuple[tuple[int, int], ThreadPoolExecutor] | None = None
"""The render threads and the (thread count, process id) they were made for."""
_MIN_CHUNK_PIXELS = 1 << 17
"""Fewest pixels given to one task: below this a hand-off to another thread (whose core torch's OpenMP
workers may still be spinning on) costs more than it gains; measured on the 2-core VM, where one frame of
257x257 still renders faster on one thread."""


def render_columns(library: ctypes.CDLL, scene: Scene, batch: Batch) -> None:
    """Runs the kernel over all of ``batch``'s rays on ``torch.get_num_threads()`` threads; ctypes releases
    the GIL, so the chunks render in parallel. Several chunks per thread even out columns of unequal depth."""
    global _pool
    threads = max(1, torch.get_num_threads())
    rays = batch.rays
    chunks = max(1, min(threads * 4, rays * scene.height // _MIN_CHUNK_PIXELS)) if threads > 1 else 1
    if chunks == 1:
        library.render_columns(ctypes.byref(scene), ctypes.byref(batch), 0, rays)
        return
    if _pool is None or _pool[0] != (threads, os.getpid()):  # a forked child has none of the parent's threads
        if _pool is not None and _pool[0][1] == os.getpid():
            _pool[1].shutdown(wait=False)
        _pool = ((threads, os.getpid()), ThreadPoolExecutor(threads, thread_name_prefix="render"))
    size = math.ceil(rays / chunks)
    jobs = [
        _pool[1].submit(library.render_columns, ctypes.byref(scene), ctypes.byref(batch), lo, min(lo + size, rays))
        for lo in range(0, rays, size)
    ]
    for job in jobs:
        job.result()


def main() -> int:
    """Builds the kernel ahead of first use (the bootstrap's step); prints where it lies."""
    try:
        print(f"render kernel: {build()}")
    except RuntimeError as error:
        print(f"render kernel not built (the renderer will use torch ops): {error}", file=sys.stderr)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
