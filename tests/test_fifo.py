"""FIFO block (hwsim.fifo) under randomly stalled producers and consumers, PyMTL3 style.

The same ring arithmetic (tail_slot / next_head) is what the cycle kernel's FIFOs use; the
end-to-end cases drive the kernel with one-entry FIFOs, where back-pressure is constant, and
check that no fragment or span is lost or duplicated.
"""
from __future__ import annotations

import numpy as np
import pytest
from numba import njit

from hwsim import fifo
from hwsim.config import load_config
from hwsim.setup import TRIANGLE_DTYPE, setup_triangles
from hwsim.span_generator import coverage, span_counts
from hwsim.unit import make_unit
from microcode.assembler import builtin_program


@pytest.mark.parametrize("depth", [1, 2, 3, 8])
@pytest.mark.parametrize("p_send, p_take", [(0.9, 0.2), (0.3, 0.9), (0.5, 0.5)])
def test_random_stalls_keep_order_lose_nothing(depth, p_send, p_take):
    rng = np.random.default_rng(depth * 100 + int(p_send * 10))
    q = fifo.Fifo(depth, width=2)
    n = 2000
    sent = received = 0
    out = []
    full_stalls = empty_stalls = 0
    for cycle in range(100 * n):
        # consumer first (as in the kernel): a slot freed now can be refilled this clock
        if rng.random() < p_take:
            row = q.pop()
            if row is None:
                empty_stalls += 1
            else:
                assert row[1] == row[0] * 7 + 1       # payload intact
                out.append(int(row[0]))
                received += 1
        if sent < n and rng.random() < p_send:
            if q.push((sent, sent * 7 + 1)):
                sent += 1
            else:
                full_stalls += 1
        assert 0 <= q.count <= depth
        if received == n:
            break
    assert out == list(range(n))
    # the harness exercised what the rates imply: back-pressure when the producer is faster,
    # starvation when the consumer is
    if p_send > p_take:
        assert full_stalls > 0
    if p_take > p_send:
        assert empty_stalls > 0


@njit(cache=True)
def _kernel_style(depth, n, p_send, p_take, seed):
    """The kernel's pattern: a (copies, depth) buffer, state [head, count], scalar ring functions."""
    np.random.seed(seed)
    buf = np.zeros((2, depth), np.int64)
    st = np.zeros((2, 2), np.int64)
    out = np.full(n, -1, np.int64)
    got = 0
    sent = 0
    for _ in range(200 * n):
        q = np.random.randint(0, 2)                  # two FIFOs, either may be touched
        if np.random.random() < p_take and st[q, 1] > 0:
            out[got] = buf[q, st[q, 0]]
            st[q, 0] = fifo.next_head(st[q, 0], depth)
            st[q, 1] -= 1
            got += 1
        if sent < n and np.random.random() < p_send and st[q, 1] < depth:
            buf[q, fifo.tail_slot(st[q, 0], st[q, 1], depth)] = sent
            st[q, 1] += 1
            sent += 1
        if got == n:
            break
    return out


@pytest.mark.parametrize("depth", [1, 4, 5])
def test_kernel_ring_arithmetic_no_loss_no_duplicates(depth):
    out = _kernel_style(depth, 3000, 0.6, 0.5, depth)
    assert (out >= 0).all()
    assert sorted(out.tolist()) == list(range(3000))      # each item exactly once
    # with two FIFOs interleaved the global order is not FIFO, but each FIFO's items are
    # increasing in the order they came out: checked via the single-queue case above


def test_zero_depth_is_rejected():
    with pytest.raises(ValueError):
        fifo.Fifo(0)


def _random_triangles(n, w, h, seed):
    rng = np.random.default_rng(seed)
    t = np.zeros(n, TRIANGLE_DTYPE)
    c = rng.uniform(0, [w, h], (n, 2))
    s = rng.uniform(0.5, 12, n)[:, None]
    t["x"] = c[:, :1] + rng.normal(0, 1, (n, 3)) * s
    t["y"] = c[:, 1:] + rng.normal(0, 1, (n, 3)) * s
    t["z"] = rng.uniform(0.02, 0.98, (n, 3))
    t["id"] = np.arange(1, n + 1)
    return t


@pytest.mark.parametrize("units", [1, 3])
def test_one_entry_fifos_everywhere_lose_no_fragment(units):
    w = h = 48
    tris = _random_triangles(300, w, h, units)
    sets = ["host.command_fifo_depth=1", "setup.fifo_depth=1", "span_gen.fifo_depth=1",
            "zunit.fragment_fifo_depth=1", f"zunit.raster_units={units}", "setup.cycles_per_triangle=1",
            "span_gen.cycles_per_span=1"]
    prog = builtin_program("double_z_front_to_back")
    tight = make_unit("cycle", load_config("ws1991", sets), prog, w, h, 24)
    tight.record_coverage = True
    ref = make_unit("functional", load_config("ws1991"), prog, w, h, 24)
    for u in (tight, ref):
        u.load_faces(tris)
    r = tight.start_pass()
    f = ref.start_pass()
    s = setup_triangles(tris, 16)
    spans, frags = span_counts(s.X, s.Y, s.bias, s.area2, w, h, 1 << 16)
    c = r.counters
    assert c["zunit.iterator.fragments"] == c["zunit.fragments"] == r.fragments == f.fragments == frags.sum()
    assert c["span_gen.spans"] == spans.sum()
    assert c["setup.triangles"] == len(tris)
    assert c["span_gen.stall_cycles.fifo_full"] + c["setup.stall_cycles.fifo_full"] > 0    # back-pressure happened
    assert (tight.coverage[0] == coverage(s.X, s.Y, s.bias, s.area2, w, h, 1 << 16)).all()
    assert (tight.item_buffer == ref.item_buffer).all() and (tight.z_buffer == ref.z_buffer).all()
