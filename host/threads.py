"""How many cores the numba kernels use: `--threads N`, else DZSIM_THREADS, else all of them
(docs/simulating.md, "Threads").

The parallel kernels (rasterizing and sorting the layers, compositing, the ray caster) split the
image by rows and keep each pixel's arithmetic sequential, so results do not depend on the count.
"""
from __future__ import annotations

import os

import numba

from host.errors import DzsimError

# Iterations (rows, mostly) per chunk of a parallel loop: threads take chunks as they finish, so an
# image whose rows cost unevenly, or a core another process holds, does not stall the rest.  It is the
# chunk of every parallel loop, the array expressions of a parallel kernel (np.zeros) included, so loops
# over many cheap items go by blocks of hwsim.setup.ITEM_BLOCK and such kernels allocate with np.empty.
CHUNK = 8


def set_threads(n: int | str | None = None) -> int:
    """Set numba's thread count (1 .. the cores numba found); returns it.  None: DZSIM_THREADS or all."""
    where = "--threads"
    if n is None:
        n, where = os.environ.get("DZSIM_THREADS"), "DZSIM_THREADS"
        if n is None or n == "":
            n = numba.config.NUMBA_NUM_THREADS
    most = numba.config.NUMBA_NUM_THREADS
    try:
        count = int(n)
    except (TypeError, ValueError):
        raise DzsimError(f"{where} {n!r}: expected a whole number of threads from 1 to {most}") from None
    if not 1 <= count <= most:
        raise DzsimError(f"{where} {n}: expected a number of threads from 1 to {most} (the cores numba uses; "
                         f"NUMBA_NUM_THREADS raises it)")
    numba.set_num_threads(count)
    numba.set_parallel_chunksize(CHUNK)
    return count


def threading_layer() -> str:
    """The numba threading layer in use (tbb, omp or workqueue); runs a tiny parallel kernel if none has run."""
    try:
        return numba.threading_layer()
    except ValueError:          # no parallel kernel has run yet in this process
        _touch(1)
        return numba.threading_layer()


@numba.njit(parallel=True, cache=True)
def _touch(n):
    total = 0
    for i in numba.prange(n):
        total += i
    return total
