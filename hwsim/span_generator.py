"""Span generator: the pixels a snapped triangle covers, one scanline span at a time.

A pixel (px, py) is sampled at its centre ((px + 1/2), (py + 1/2)) pixels.  Edge i of a CCW
triangle has the exact integer edge function
    E_i(P) = (b.x - a.x) (P.y - a.y) - (b.y - a.y) (P.x - a.x),  a = v[i+1], b = v[i+2],
and a centre is covered when E_i >= bias_i for all three edges (bias 0 on top and left edges,
1 on the others: SPEC §4's top-left rule).  Along a row E_i is affine in px, so each row's
covered pixels are one span [lo, hi], solved exactly in integers: no per-pixel edge test.
"""
from __future__ import annotations

import numpy as np
from numba import njit

from hwsim.zunit import quantize


@njit(cache=True, inline="always")
def row_range(Y, t, one, height):
    """Rows whose centres lie within triangle t's y extent, clipped to the image: (first, last)."""
    half = one >> 1
    ymin = min(Y[t, 0], Y[t, 1], Y[t, 2])
    ymax = max(Y[t, 0], Y[t, 1], Y[t, 2])
    first = -((half - ymin) // one)          # ceil((ymin - half) / one)
    last = (ymax - half) // one
    return max(first, 0), min(last, height - 1)


@njit(cache=True, inline="always")
def edge_at_row(X, Y, t, i, py, one):
    """Edge i's value at pixel (0, py) and its increment per pixel in x: (E0, A)."""
    half = one >> 1
    a = (i + 1) % 3
    b = (i + 2) % 3
    dx = X[t, b] - X[t, a]
    dy = Y[t, b] - Y[t, a]
    py_c = py * one + half
    return dx * (py_c - Y[t, a]) - dy * (half - X[t, a]), -dy * one


@njit(cache=True, inline="always")
def row_span(X, Y, bias, t, py, one, width):
    """Covered pixels of triangle t on row py: (lo, hi), empty when lo > hi."""
    lo = 0
    hi = width - 1
    for i in range(3):
        e0, a = edge_at_row(X, Y, t, i, py, one)
        b = bias[t, i]
        if a > 0:
            lo = max(lo, -((e0 - b) // a))      # px >= ceil((b - e0) / a)
        elif a < 0:
            hi = min(hi, (e0 - b) // (-a))      # px <= floor((e0 - b) / -a)
        elif e0 < b:
            return 1, 0
    return lo, hi


@njit(cache=True, inline="always")
def fragment_depth(X, Y, Z, area2, t, px, py, one):
    """Normalized depth at pixel centre (px, py): barycentric from the exact edge functions."""
    half = one >> 1
    pxc = px * one + half
    pyc = py * one + half
    acc = 0.0
    for i in range(3):
        a = (i + 1) % 3
        b = (i + 2) % 3
        e = (X[t, b] - X[t, a]) * (pyc - Y[t, a]) - (Y[t, b] - Y[t, a]) * (pxc - X[t, a])
        acc += float(e) * Z[t, i]
    return acc / float(area2[t])


@njit(cache=True)
def coverage(X, Y, bias, area2, width, height, one):
    """Per-pixel count of covering triangles (for tests of watertightness): (height, width) int32."""
    count = np.zeros((height, width), np.int32)
    for t in range(X.shape[0]):
        if area2[t] == 0:
            continue
        first, last = row_range(Y, t, one, height)
        for py in range(first, last + 1):
            lo, hi = row_span(X, Y, bias, t, py, one, width)
            for px in range(lo, hi + 1):
                count[py, px] += 1
    return count


@njit(cache=True)
def span_counts(X, Y, bias, area2, width, height, one):
    """Per triangle: (spans, fragments) it generates; what the timing models charge per pass."""
    n = X.shape[0]
    spans = np.zeros(n, np.int64)
    frags = np.zeros(n, np.int64)
    for t in range(n):
        if area2[t] == 0:
            continue
        first, last = row_range(Y, t, one, height)
        for py in range(first, last + 1):
            lo, hi = row_span(X, Y, bias, t, py, one, width)
            if lo <= hi:
                spans[t] += 1
                frags[t] += hi - lo + 1
    return spans, frags


# Span records of `frame_spans` (int64 columns).
S_ROW, S_LO, S_HI, S_Z0, S_GAP = range(5)


@njit(cache=True, nogil=True)
def frame_spans(X, Y, Z, area2, bias, one, width, height, scale):
    """The span generator's and Z iterator's arithmetic for every triangle of the frame, done once
    per frame on the host (it is the same every pass; the kernel charges its clocks per pass).

    Returns (span0, rows, tail, spans, zs):
      span0 (T + 1)  triangle t's non-empty spans are spans[span0[t]:span0[t + 1]], in row order
      rows (T)       rows the span generator walks (centres in the clipped y extent); 0 = culled
      tail (T)       rows after the last non-empty span (all rows when there is none)
      spans (S, 5)   row, lo, hi, z0, gap: pixels lo..hi of the row have stored depths
                     zs[z0 + px - lo]; gap = rows walked since the previous span (or since the
                     triangle's first row), this one included
      zs (F)         every fragment's stored depth (span_generator.fragment_depth, zunit.quantize)
    Coverage and depths are exactly hwsim.span_generator's row_range / row_span / fragment_depth.
    """
    T = X.shape[0]
    n_spans, n_frags = span_counts(X, Y, bias, area2, width, height, one)
    span0 = np.zeros(T + 1, np.int64)
    for t in range(T):
        span0[t + 1] = span0[t] + n_spans[t]
    spans = np.empty((span0[T], 5), np.int64)
    zs = np.empty(n_frags.sum())
    rows = np.zeros(T, np.int64)
    tail = np.zeros(T, np.int64)
    k = 0
    m = 0
    for t in range(T):
        if area2[t] == 0:
            continue
        first, last = row_range(Y, t, one, height)
        if first > last:
            continue
        rows[t] = last - first + 1
        prev = first - 1
        for py in range(first, last + 1):
            lo, hi = row_span(X, Y, bias, t, py, one, width)
            if lo > hi:
                continue
            spans[k, S_ROW] = py
            spans[k, S_LO] = lo
            spans[k, S_HI] = hi
            spans[k, S_Z0] = m
            spans[k, S_GAP] = py - prev
            prev = py
            k += 1
            for px in range(lo, hi + 1):
                zs[m] = quantize(fragment_depth(X, Y, Z, area2, t, px, py, one), scale)
                m += 1
        tail[t] = last - prev
    return span0, rows, tail, spans, zs
