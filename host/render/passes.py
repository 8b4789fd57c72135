"""Where `dzsim simulate --jobs N / --scheduler ADDRESS` runs the cycle level's passes (hwsim.parallel;
docs/simulating.md).

Local: N threads in this process.  The cycle kernel releases the GIL (numba `nogil`), so the
threads run on N cores at once with no process start-up and no copies of the triangles (the
kernel's inputs are shared read-only; each thread has its own frame memories).
Dask: the workers of a distributed cluster (connected as `dzsim sweep --scheduler` does); the
frame's triangles are scattered to every worker once, each pass ships its previous_z.
"""
from __future__ import annotations

import os

from host.errors import DzsimError, one_line

MAX_JOBS = 1024


def connect_cluster(address: str):
    """A dask distributed client of the scheduler at `address` (`--scheduler`)."""
    try:
        from distributed import Client
    except ImportError:
        raise DzsimError("--scheduler needs the dask distributed package: pip install 'dzsim[cluster]'") from None
    try:
        return Client(address, timeout="20s", set_as_default=False)
    except Exception as e:     # noqa: BLE001 - OSError, TimeoutError, ValueError (bad address)
        raise DzsimError(f"--scheduler {address}: cannot connect ({one_line(e)})") from None


def check_jobs(jobs: int | None) -> None:
    if jobs is not None and not 1 <= jobs <= MAX_JOBS:
        raise DzsimError(f"--jobs {jobs}: should be between 1 and {MAX_JOBS}")


class ThreadPool:
    """`jobs` threads of this process."""

    shares_memory = True

    def __init__(self, jobs: int):
        from concurrent.futures import ThreadPoolExecutor
        self.workers = jobs
        self.pool = ThreadPoolExecutor(max_workers=jobs, thread_name_prefix="dzsim-pass")

    def share(self, frame):
        return frame

    def submit(self, fn, *args):
        return self.pool.submit(fn, *args)

    def close(self) -> None:
        self.pool.shutdown(wait=True, cancel_futures=True)


class DaskPool:
    """The worker threads of a Dask cluster."""

    shares_memory = False

    def __init__(self, address: str):
        self.client = connect_cluster(address)
        self.workers = max(1, sum(self.client.nthreads().values()))

    def share(self, frame):
        return self.client.scatter(frame, broadcast=True, hash=False)

    def submit(self, fn, *args):
        return self.client.submit(fn, *args, pure=False)

    def close(self) -> None:
        self.client.close()


def open_pool(jobs: int | None, scheduler: str | None):
    """The pool for the cycle level's passes, or None to simulate them one after another in this process
    (`jobs` 1, or one core).  `jobs` None: every core; more jobs than cores run one per core (each
    thread holds its own frame memories)."""
    check_jobs(jobs)
    if scheduler:
        return DaskPool(scheduler)
    cores = os.cpu_count() or 1
    n = min(jobs, cores) if jobs else cores
    return ThreadPool(n) if n > 1 else None
