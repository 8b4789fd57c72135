"""Execution of a micro-program on one fragment, in numba.

`execute(code, z, zb, pz)` runs the program's ops in order and returns the fragment's
write flags: bit 0 write Z_buffer, bit 1 write the item id, bit 2 set `modified`.

The ISA has only compares and logic over the three depth registers, so a program's function
is a function of the order relations among (z, zb, pz).  `truth_table` runs `execute` on all
27 orderings of three values and tabulates the flags; the functional model looks fragments up
in that table (index `relation_index`), the cycle model executes the program per fragment,
and tests check that both agree.
"""
from __future__ import annotations

import numpy as np
from numba import njit

from microcode.assembler import OPCODES

RDZ, RDP, CLT, CGT, CLE, CGE, CEQ, AND, OR, NOT, WRZ, WRI, MOD, STEP = (OPCODES[n] for n in (
    "rdz", "rdp", "clt", "cgt", "cle", "cge", "ceq", "and", "or", "not", "wrz", "wri", "mod", "step"))
WRITE_Z, WRITE_ID, SET_MODIFIED = 1, 2, 4


@njit(cache=True)
def execute(code, z, zb, pz):
    """Run `code` ((n, 4) int32) on one fragment; returns the write flags (uint8)."""
    return execute_regs(code, z, zb, pz, np.empty(3), np.zeros(8, np.bool_))


@njit(cache=True)
def execute_regs(code, z, zb, pz, d, c):
    """`execute` with the register file passed in: d (3,) float64 depth registers, c (8,) bool condition
    bits, both overwritten (a kernel allocates them once, not per fragment)."""
    d[0] = z
    d[1] = np.inf
    d[2] = np.inf
    c[:] = False
    flags = 0
    for n in range(code.shape[0]):
        op, a, b, e = code[n, 0], code[n, 1], code[n, 2], code[n, 3]
        if op == RDZ:
            d[1] = zb
        elif op == RDP:
            d[2] = pz
        elif op == CLT:
            c[a] = d[b] < d[e]
        elif op == CGT:
            c[a] = d[b] > d[e]
        elif op == CLE:
            c[a] = d[b] <= d[e]
        elif op == CGE:
            c[a] = d[b] >= d[e]
        elif op == CEQ:
            c[a] = d[b] == d[e]
        elif op == AND:
            c[a] = c[b] and c[e]
        elif op == OR:
            c[a] = c[b] or c[e]
        elif op == NOT:
            c[a] = not c[b]
        elif op == WRZ:
            if c[a]:
                flags |= WRITE_Z
        elif op == WRI:
            if c[a]:
                flags |= WRITE_ID
        elif op == MOD:
            if c[a]:
                flags |= SET_MODIFIED
    return np.uint8(flags)


@njit(cache=True, inline="always")
def relation_index(z, zb, pz):
    """Index into a truth table: 9 rel(z, zb) + 3 rel(z, pz) + rel(zb, pz), rel(a, b) = 0 when a < b, 1 when
    a == b, 2 when a > b (branch-free: int(a >= b) + int(a > b))."""
    return (9 * (int(z >= zb) + int(z > zb)) + 3 * (int(z >= pz) + int(z > pz))
            + int(zb >= pz) + int(zb > pz))


def truth_table(program) -> np.ndarray:
    """(27,) uint8 write flags of `program` for every ordering of (z, zb, pz).

    Run by the interpreter on the kernels' own Python functions (`py_func`): 27 fragments cost less than
    compiling them, which a command that never executes microcode per fragment would otherwise pay."""
    table = np.zeros(27, np.uint8)
    d, c = np.empty(3), np.zeros(8, np.bool_)
    for z in range(3):
        for zb in range(3):
            for pz in range(3):
                table[relation_index.py_func(z, zb, pz)] = execute_regs.py_func(program.code, float(z), float(zb),
                                                                                float(pz), d, c)
    return table
