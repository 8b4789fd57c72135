"""Kernels with parallel loops (numba prange), each compiled on demand in one of two variants.

numba compiles a parallel kernel in about twice the time of the same function without threads,
and a loop over little work gains nothing from threads.  `parallel_kernel` gives each such
function a serial variant (prange runs as range) and a parallel one, both cached on disk
(`cache=True`), and a call runs the parallel variant only when the process has more than one
thread (`host.threads.set_threads`) and the call's largest array argument has at least
`PARALLEL_MIN` elements.  So a small scene, the default one of a fresh install included, compiles
and loads only serial code.  The kernels split their work by rows or blocks and keep each item's
arithmetic sequential, so both variants give the same results bit for bit.
"""
from __future__ import annotations

import functools
import types

import numba
import numpy as np

PARALLEL_MIN = 1 << 21          # elements of a call's largest array from which threads run it


def _copy(fn, suffix: str):
    """fn under another qualified name: numba keys its disk cache on the name, so the serial variant's entries do
    not replace the parallel one's."""
    g = types.FunctionType(fn.__code__, fn.__globals__, fn.__name__ + suffix, fn.__defaults__, fn.__closure__)
    g.__qualname__ = fn.__qualname__ + suffix
    g.__module__ = fn.__module__
    g.__doc__ = fn.__doc__
    return g


class ParallelKernel:
    """A numba function with prange loops: the serial variant (`serial`) or the parallel one (`parallel`), chosen
    per call by `parallel_wanted`."""

    def __init__(self, fn):
        functools.update_wrapper(self, fn)
        self.py_func = fn
        self.parallel = numba.njit(cache=True, parallel=True)(fn)
        self.serial = numba.njit(cache=True)(_copy(fn, "__serial"))

    def __call__(self, *args):
        return (self.parallel if parallel_wanted(args) else self.serial)(*args)


def parallel_wanted(args) -> bool:
    """Whether a call with these arguments runs on threads: more than one thread, and enough work."""
    if numba.get_num_threads() < 2:
        return False
    return max((a.size for a in args if isinstance(a, np.ndarray)), default=0) >= PARALLEL_MIN


def parallel_kernel(fn) -> ParallelKernel:
    """Decorator for a kernel with prange loops (in place of `@njit(cache=True, parallel=True)`)."""
    return ParallelKernel(fn)
