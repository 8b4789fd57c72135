"""FIFO block: bounded first-in first-out queues between pipeline stages, in numba.

A FIFO is a ring of `depth` payload rows plus a (head, count) state.  The cycle kernel
(hwsim.pipeline) keeps the rows in arrays and moves the state with the scalar functions here:
they take and return integers only, so numba inlines them without the reference-count traffic
that passing arrays to a function costs in a large kernel.  `Fifo` wraps the same functions for tests and Python
use.

Protocol: a stage pushes at most once and pops at most once per clock.  A full FIFO
back-pressures its producer (the producer counts `stall_cycles.fifo_full`), an empty one
starves its consumer (`stall_cycles.fifo_empty`).  The kernel evaluates consumers before
producers, so a slot freed by a pop can be refilled in the same clock (a two-port FIFO) and
an item pushed in clock c is seen by its consumer in clock c + 1.
"""
from __future__ import annotations

import numpy as np
from numba import njit


@njit(cache=True, inline="always")
def tail_slot(head, count, depth):
    """Ring index a push writes (valid only when count < depth)."""
    slot = head + count
    return slot - depth if slot >= depth else slot


@njit(cache=True, inline="always")
def next_head(head, depth):
    """Head after a pop."""
    h = head + 1
    return 0 if h >= depth else h


class Fifo:
    """One FIFO of int64 rows (tests and Python-side use); the kernel uses the same functions."""

    def __init__(self, depth: int, width: int = 1):
        if depth < 1:
            raise ValueError(f"FIFO depth must be at least 1, got {depth}")
        self.buf = np.zeros((depth, width), np.int64)
        self.head = 0
        self.count = 0

    @property
    def depth(self) -> int:
        return self.buf.shape[0]

    def full(self) -> bool:
        return self.count >= self.depth

    def empty(self) -> bool:
        return self.count == 0

    def push(self, row) -> bool:
        """Append a row; False (nothing stored) when full."""
        if self.full():
            return False
        self.buf[tail_slot(self.head, self.count, self.depth)] = row
        self.count += 1
        return True

    def pop(self):
        """Remove and return the oldest row; None when empty."""
        if self.empty():
            return None
        row = self.buf[self.head].copy()
        self.head = next_head(self.head, self.depth)
        self.count -= 1
        return row
