"""The fragment program compiled into logic: compares, logic ops and write enables.

`conditions(code, z, zb, pz)` turns a micro-program (microcode.assembler.Program.code) into
Amaranth expressions of the three write flags, following microcode.execute op by op: the depth
registers start as z, +inf, +inf (a register never read stays +inf, so its compares fold to
constants), condition bits start at 0.  The same function builds the hardwired unit's decision
logic, the synthesized compare stage and the microsequencer's per-word datapath, so function
and timing come from one definition.
"""
from __future__ import annotations

from amaranth.hdl import Const, Elaboratable, Module, Signal, unsigned

from microcode.execute import AND, CEQ, CGE, CGT, CLE, CLT, MOD, NOT, OR, RDP, RDZ, WRI, WRZ

INF = None          # a depth register holding +inf


def _compare(op, a, b):
    if a is INF or b is INF:
        # +inf against a finite value (or both +inf, which are equal)
        rel = 0 if a is INF and b is INF else (1 if a is INF else -1)     # sign of a - b
        value = {CLT: rel < 0, CGT: rel > 0, CLE: rel <= 0, CGE: rel >= 0, CEQ: rel == 0}[op]
        return Const(int(value), 1)
    return {CLT: a < b, CGT: a > b, CLE: a <= b, CGE: a >= b, CEQ: a == b}[op]


def step_op(row, d: dict, c: dict):
    """Apply one op ((opcode, a, b, e) of Program.code) to the register maps; returns (kind, flag
    condition) for a write op, else None.  d: depth register -> value; c: condition bit -> value."""
    op, a, b, e = (int(x) for x in row)
    if op == RDZ:
        d[1] = d["zb_read"]
    elif op == RDP:
        d[2] = d["pz_read"]
    elif op in (CLT, CGT, CLE, CGE, CEQ):
        c[a] = _compare(op, d[b], d[e])
    elif op == AND:
        c[a] = c[b] & c[e]
    elif op == OR:
        c[a] = c[b] | c[e]
    elif op == NOT:
        c[a] = ~c[b]
    elif op in (WRZ, WRI, MOD):
        return {WRZ: "z", WRI: "id", MOD: "mod"}[op], c[a]
    return None


def conditions(code, z, zb, pz) -> dict:
    """{'z': write Z_buffer, 'id': write the item buffer, 'mod': set `modified`} as 1-bit
    expressions of the fragment's depth z and the words read, zb (Z_buffer) and pz (previous_Z)."""
    d = {0: z, 1: INF, 2: INF, "zb_read": zb, "pz_read": pz}
    c = {i: Const(0, 1) for i in range(8)}
    flags = {"z": Const(0, 1), "id": Const(0, 1), "mod": Const(0, 1)}
    for row in code:
        w = step_op(row, d, c)
        if w is not None:
            flags[w[0]] = flags[w[0]] | w[1]
    return flags


def word_ops(program) -> list[list]:
    """Program.code rows grouped by micro-instruction word (the order of Program.words)."""
    out, n = [], 0
    for word in program.words:
        out.append([program.code[n + k] for k in range(len(word))])
        n += len(word)
    return out


class CompareStage(Elaboratable):
    """The hardwired compare stage as synthesized: registered z, Z_buffer and previous_Z words,
    the program's compares and logic, registered write enables.  With `pipelined_and` and a
    program with logic ops, the compare results are registered and the logic is a stage of its own.
    """

    def __init__(self, program, z_bits: int, pipelined_and: bool):
        self.program, self.pipelined = program, pipelined_and
        self.z = Signal(unsigned(z_bits))
        self.zb = Signal(unsigned(z_bits))
        self.pz = Signal(unsigned(z_bits))
        self.we_z = Signal(reset_less=True)
        self.we_id = Signal(reset_less=True)
        self.set_mod = Signal(reset_less=True)

    def ports(self):
        return [self.z, self.zb, self.pz, self.we_z, self.we_id, self.set_mod]

    def elaborate(self, platform):
        m = Module()
        # datapath registers: no reset (as a real pipeline; a reset would add a mux per bit)
        z, zb, pz = (Signal.like(x, reset_less=True, name=f"{x.name}_reg") for x in (self.z, self.zb, self.pz))
        m.d.sync += [z.eq(self.z), zb.eq(self.zb), pz.eq(self.pz)]
        d = {0: z, 1: INF, 2: INF, "zb_read": zb, "pz_read": pz}
        c = {i: Const(0, 1) for i in range(8)}
        flags = {"z": Const(0, 1), "id": Const(0, 1), "mod": Const(0, 1)}
        staged: set = set()                     # condition bits read through the pipeline register
        for row in self.program.code:
            op = int(row[0])
            if self.pipelined and op in (AND, OR, NOT):
                # the logic stage reads compare results through a pipeline register
                for k in (int(row[2]), int(row[3])):
                    if k >= 0 and k not in staged:
                        r = Signal(name=f"c{k}_reg", reset_less=True)
                        m.d.sync += r.eq(c[k])
                        staged.add(k)
                        c[k] = r
            w = step_op(row, d, c)
            if w is not None:
                flags[w[0]] = flags[w[0]] | w[1]
        m.d.sync += [self.we_z.eq(flags["z"]), self.we_id.eq(flags["id"]), self.set_mod.eq(flags["mod"])]
        return m


class MicroSequencer(Elaboratable):
    """The microcoded fragment engine as synthesized: a word counter stepping the program (its
    control store compiled in), a condition-bit register file written by each word's ops from the
    values at the word's start, registered write flags.

    The clock with `start` high is the first clock of word 0 (the read word: z, zb, pz are taken
    from the inputs); word w then takes word_cycles[w] clocks (hwsim.timing's word cost), so the
    last word ends sum(word_cycles) - 1 clocks after `start` and we_* hold the fragment's flags
    from the next clock until the next `start`.
    """

    def __init__(self, program, z_bits: int, word_cycles):
        self.program, self.word_cycles = program, tuple(int(x) for x in word_cycles)
        self.start = Signal()
        self.z = Signal(unsigned(z_bits))
        self.zb = Signal(unsigned(z_bits))
        self.pz = Signal(unsigned(z_bits))
        self.busy = Signal()
        self.we_z = Signal()
        self.we_id = Signal()
        self.set_mod = Signal()

    def ports(self):
        return [self.start, self.z, self.zb, self.pz, self.busy, self.we_z, self.we_id, self.set_mod]

    def elaborate(self, platform):
        m = Module()
        words = word_ops(self.program)
        n, wc = len(words), self.word_cycles
        wr = Signal(range(n + 1), init=n)                 # the word executing; n = idle
        left = Signal(range(max(wc) + 1))                 # clocks left in the word after this one
        dz = [Signal.like(self.z, name=f"d{i}") for i in range(3)]
        cr = [Signal(name=f"c{i}") for i in range(8)]
        fl = {"z": self.we_z, "id": self.we_id, "mod": self.set_mod}
        m.d.comb += self.busy.eq(wr != n)

        def run_word(w, dvals, cvals, fvals):
            """Sync updates of word w's ops on register values (dvals, cvals, fvals at the word's start)."""
            d = {0: dvals[0], 1: INF, 2: INF, "zb_read": dvals[1], "pz_read": dvals[2]}
            for prev in words[:w]:                      # reads of earlier words loaded zb / pz
                for row in prev:
                    step_op(row, d, {i: Const(0, 1) for i in range(8)})
            c = dict(enumerate(cvals))
            f = dict(fvals)
            for row in words[w]:
                res = step_op(row, d, c)
                if res is not None:
                    f[res[0]] = f[res[0]] | res[1]
            ups = [cr[i].eq(c[i]) for i in range(8) if c[i] is not cvals[i]]
            ups += [fl[k].eq(f[k]) for k in fl if f[k] is not fvals[k]]
            return ups

        def advance(w):
            """Sync updates when word w's last clock is this one."""
            if w + 1 < n:
                return [wr.eq(w + 1), left.eq(wc[w + 1] - 1)]
            return [wr.eq(n)]

        with m.If(self.start):
            zero = {k: Const(0, 1) for k in fl}
            m.d.sync += [dz[0].eq(self.z), dz[1].eq(self.zb), dz[2].eq(self.pz)]
            m.d.sync += [r.eq(0) for r in cr] + [f.eq(0) for f in fl.values()]
            if wc[0] == 1:
                m.d.sync += run_word(0, (self.z, self.zb, self.pz), [Const(0, 1)] * 8, zero)
                m.d.sync += advance(0)
            else:
                m.d.sync += [wr.eq(0), left.eq(wc[0] - 2)]
        for w in range(n):
            with m.Elif((wr == w) & (left == 0)):
                m.d.sync += run_word(w, dz, cr, {k: fl[k] for k in fl})
                m.d.sync += advance(w)
            with m.Elif(wr == w):
                m.d.sync += left.eq(left - 1)
        return m
