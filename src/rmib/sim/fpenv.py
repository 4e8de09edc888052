"""Floating-point environment for the CPU kernels: denormals flushed to zero, only while stepping.

A sheet at rest has displacements of ~1e-20 m whose products are float32 denormals, ~50x slower on
x86; with flush-to-zero + denormals-are-zero (MXCSR bits 0x8040) the step is ~2.5x faster at rest and
no result above 1e-38 changes. The mode is set only around the kernel launches of a step, never
process-wide: host libraries assume IEEE denormals (scipy's cKDTree crashed under a global flush,
and exact geometric predicates such as TetGen's rely on gradual underflow).
"""

from __future__ import annotations

import ctypes
import platform
from contextlib import contextmanager

_FLUSH_BITS = 0x8040  # MXCSR: FTZ (bit 15) | DAZ (bit 6)
_ENV_SIZE = 32  # glibc fenv_t on x86-64: 28 bytes of x87 state, then the 4-byte mxcsr
_libm = None


def _load_libm():
    global _libm
    if _libm is None:
        _libm = False
        if platform.machine() in ("x86_64", "AMD64") and platform.system() == "Linux":
            try:
                _libm = ctypes.CDLL("libm.so.6")
            except OSError:
                pass
    return _libm or None


@contextmanager
def flushed_denormals():
    """FTZ + DAZ on this thread (where Warp runs its CPU kernels) inside the block; the previous
    environment is restored on exit. A no-op where it is not x86-64 glibc."""
    libm = _load_libm()
    saved = (ctypes.c_ubyte * _ENV_SIZE)()
    if libm is None or libm.fegetenv(saved) != 0:
        yield
        return
    flushed = (ctypes.c_ubyte * _ENV_SIZE).from_buffer_copy(saved)
    mxcsr = int.from_bytes(bytes(flushed[28:32]), "little") | _FLUSH_BITS
    flushed[28:32] = (ctypes.c_ubyte * 4)(*mxcsr.to_bytes(4, "little"))
    libm.fesetenv(flushed)
    try:
        yield
    finally:
        libm.fesetenv(saved)


def denormals_flushed() -> bool:
    """True when FTZ and DAZ are set on this thread now (for tests)."""
    libm = _load_libm()
    env = (ctypes.c_ubyte * _ENV_SIZE)()
    if libm is None or libm.fegetenv(env) != 0:
        return False
    return int.from_bytes(bytes(env[28:32]), "little") & _FLUSH_BITS == _FLUSH_BITS
