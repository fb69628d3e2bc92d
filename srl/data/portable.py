"""Portable arithmetic: the same dataset bytes from the same settings on any x86-64 CPU.

numpy, torch and the BLAS libraries choose their kernels by the CPU they run on, and the
kernels of an AVX-512 CPU can round in the last bit otherwise than an AVX2 CPU's. MuJoCo's
contacts amplify such a bit into another trajectory within an episode, so the same
generator settings gave other bytes on another CPU (``insertion``: ``ad1c0613c6a5`` on an AVX-512 machine against
``abc3695ef17a`` on an AVX2 one; docs/results/datasets.md). Generation therefore runs its
workers with every library pinned to the x86-64-v3 level (AVX2 and FMA), which each of
them reads from the environment when it first loads: :data:`PORTABLE_ENV`, set for the
processes :func:`portable_workers` starts. With it, the AVX-512 machine wrote the AVX2
machine's bytes (``abc3695ef17a``).

The pinned level is the one most x86-64 CPUs of the last decade have. A CPU below it (no
AVX2 or FMA) is not pinned and runs its own kernels, nor is a CPU of another architecture;
:func:`arithmetic` says which held, and the manifest records it.
"""

from __future__ import annotations

import contextlib
import os
import platform
from collections.abc import Iterator

__all__ = ["PORTABLE_ENV", "LEVEL", "arithmetic", "portable_workers", "unpinned"]

#: The CPU level every library is pinned to.
LEVEL = "x86-64-v3"
#: Each library's switch, read once when the library loads (so only a new process obeys).
PORTABLE_ENV = {
    # numpy's runtime dispatch (names it does not know are ignored)
    "NPY_DISABLE_CPU_FEATURES": "X86_V4 AVX512_SKX AVX512_CLX AVX512_CNL AVX512_ICL AVX512_SPR",
    "ATEN_CPU_CAPABILITY": "avx2",  # torch's vectorised kernels
    "MKL_ENABLE_INSTRUCTIONS": "AVX2",  # torch's BLAS and FFT (MKL)
    "ONEDNN_MAX_CPU_ISA": "AVX2",  # torch's convolutions and matmuls (oneDNN)
    "OPENBLAS_CORETYPE": "Haswell",  # numpy's BLAS (OpenBLAS)
}
# Kernels above the pinned level, as numpy and torch name them.
_NUMPY_ABOVE = ("X86_V4", "AVX512_SKX")
_TORCH_AT_MOST = ("DEFAULT", "NO AVX", "AVX2")


def _pinnable() -> bool:
    """Whether this CPU reaches the pinned level: x86-64 with AVX2 and FMA (below it, a
    library told to run AVX2 kernels would stop on an illegal instruction)."""
    if platform.machine().lower() not in ("x86_64", "amd64"):
        return False
    from numpy._core._multiarray_umath import __cpu_features__  # what the CPU has

    return bool(__cpu_features__.get("AVX2") and __cpu_features__.get("FMA3"))


@contextlib.contextmanager
def portable_workers(enabled: bool = True) -> Iterator[None]:
    """Sets :data:`PORTABLE_ENV` in ``os.environ`` while the block runs, so that the worker
    processes started in it load numpy and torch pinned; restores the environment after.

    This process's own libraries are already loaded and stay as they are: the arithmetic
    that makes the data has to run in those workers.
    """
    if not (enabled and _pinnable()):
        yield
        return
    saved = {key: os.environ.get(key) for key in PORTABLE_ENV}
    os.environ.update(PORTABLE_ENV)
    try:
        yield
    finally:
        for key, value in saved.items():
            if value is None:
                os.environ.pop(key, None)
            else:
                os.environ[key] = value


def unpinned() -> list[str]:
    """The libraries of this process that run kernels above :data:`LEVEL` (empty: pinned)."""
    import torch
    from numpy._core._multiarray_umath import __cpu_features__

    found = []
    if any(__cpu_features__.get(name) for name in _NUMPY_ABOVE):
        found.append("numpy")
    capability = torch.backends.cpu.get_cpu_capability()
    if capability not in _TORCH_AT_MOST:
        found.append(f"torch ({capability})")
    return found


def arithmetic(pinned: bool) -> dict:
    """What the manifest records of the arithmetic that made a dataset: the pinned level
    (or why none), the CPU and the library versions."""
    import mujoco
    import numpy
    import torch

    return {
        "pinned": LEVEL if pinned and _pinnable() else None,
        "machine": platform.machine(),
        "cpu": _cpu_name(),
        "numpy": numpy.__version__,
        "torch": torch.__version__,
        "mujoco": mujoco.__version__,
    }


def _cpu_name() -> str:
    try:
        with open("/proc/cpuinfo") as info:
            for line in info:
                if line.startswith("model name"):
                    return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or "unknown"
