"""FIFO block in Amaranth: the span and fragment FIFOs of the raster units (hwsim/fifo.py's protocol).

A ring of `depth` entries with a level register.  `r_valid` while an entry is held, `r_data`
the oldest entry (combinational), `r_en` pops it at the clock edge; `w_en` pushes `w_data`.
`w_rdy` counts this clock's pop, so a slot freed in a clock can be refilled in the same clock
(the cycle level evaluates consumers before producers); an entry pushed in clock c is seen by
the consumer from clock c + 1.
"""
from __future__ import annotations

from amaranth.hdl import Elaboratable, Module, Mux, Signal
from amaranth.lib.memory import Memory


class Fifo(Elaboratable):
    def __init__(self, width: int, depth: int):
        self.width, self.depth = width, depth
        self.w_en = Signal()
        self.w_data = Signal(width)
        self.w_rdy = Signal()
        self.r_en = Signal()
        self.r_data = Signal(width)
        self.r_valid = Signal()
        self.level = Signal(range(depth + 1))

    def elaborate(self, platform):
        m = Module()
        mem = m.submodules.mem = Memory(shape=self.width, depth=self.depth, init=[])
        head = Signal(range(self.depth))
        tail = Signal(range(self.depth))
        rd = mem.read_port(domain="comb")
        wr = mem.write_port()
        pop = Signal()
        push = Signal()
        last = self.depth - 1
        m.d.comb += [
            self.r_valid.eq(self.level != 0),
            rd.addr.eq(head),
            self.r_data.eq(rd.data),
            pop.eq(self.r_en & self.r_valid),
            self.w_rdy.eq((self.level != self.depth) | pop),
            push.eq(self.w_en & self.w_rdy),
            wr.addr.eq(tail),
            wr.data.eq(self.w_data),
            wr.en.eq(push),
        ]
        m.d.sync += self.level.eq(self.level + push - pop)
        with m.If(pop):
            m.d.sync += head.eq(_next(head, last))
        with m.If(push):
            m.d.sync += tail.eq(_next(tail, last))
        return m


def _next(ptr, last: int):
    return Mux(ptr == last, 0, ptr + 1)
