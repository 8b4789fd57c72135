"""The raster units in Amaranth: span FIFO -> Z iterator -> fragment FIFO -> fragment unit <->
memory banks, one clock domain, built from an RtlSpec (hwsim/rtl/spec.py).

Per raster unit u (pixels px mod units == u):
  span FIFO       spans pushed by the span source (`push` bit u, `span_in`), `room` bit u
  Z iterator      walks the head span's pixels of unit u, one per clock while the fragment FIFO
                  has room; the span leaves its FIFO with its last pixel.  The fragment's depth
                  comes from the frame's depth table `zs` (the span generator's plane evaluation,
                  hwsim.span_generator.frame_spans: float arithmetic the RTL does not redo)
  fragment FIFO   (face id, px, py, z)
  fragment unit   reads z_buffer / previous_z of the head fragment, evaluates the program's
                  condition network (hwsim.rtl.conditions), checks the banks and issues or stalls;
                  the writes of z_buffer, the item buffer and `modified` happen `decide` clocks
                  after issue, through a delay line.  microcoded: a MicroSequencer steps the
                  program's words on the fragment and its flags drive the writes; one fragment per
                  `issue` clocks.
Memory banks (the cycle level's model, hwsim/README.md "Memory"): per bank of z_buffer,
previous_z and the item buffer (one set when shared) the clock it is free from and whether a
write holds it.  The cycle level decides a fragment's read-modify-write hold when it issues,
from the fragment's own comparison; the RTL does the same: its read ports are asynchronous and
the condition network sees the words in the issue clock (`look-ahead`), while the memory writes
wait for the decision clock.  Units claim banks in unit order within a clock (unit u sees the
claims of units < u), as the cycle level evaluates them.

`RasterUnits.elaborate` builds these blocks per unit in this order, one method each: `_z_iterator`,
`_fragment` (the head fragment's reads and condition network), `_issue` (with BankTables.check),
`_reserve` (BankTables.claim), `_write_delay_line`, `_write_ports`; then the bank tables' writes.

Counters are registers of the design (32 bits), one set per raster unit; `now` counts clocks and
`last_done` is the last clock a bank is reserved to or a decision lands on (the pass's drain).
"""
from __future__ import annotations

from dataclasses import dataclass

from amaranth.hdl import Cat, Const, Elaboratable, Module, Mux, Signal, unsigned
from amaranth.lib.memory import Memory

from hwsim.rtl.conditions import MicroSequencer, conditions
from hwsim.rtl.fifo import Fifo

UNIT_COUNTERS = ("zunit.fragments", "zunit.z_writes", "zunit.id_writes", "zunit.stall_cycles.fifo_empty",
                 "zunit.stall_cycles.memory_bandwidth", "zunit.stall_cycles.rmw_turnaround",
                 "zunit.starved_by.iterator", "zunit.starved_by.span_gen", "zunit.starved_by.setup",
                 "zunit.starved_by.bus", "zunit.starved_by.fill_drain", "zunit.iterator.spans",
                 "zunit.iterator.fragments", "zunit.iterator.stall_cycles.fifo_full",
                 "zunit.iterator.stall_cycles.fifo_empty")
BANK_COUNTERS = ("memory.z_buffer.busy_cycles", "memory.previous_z.busy_cycles", "memory.item_buffer.busy_cycles")
# up_cause: what the span source is doing, for the starved_by counters
CAUSE_SPAN_GEN, CAUSE_SETUP, CAUSE_BUS, CAUSE_FILL = range(4)
CW = 32             # counter and clock register width


def bits(n: int) -> int:
    return max(1, int(n).bit_length())


class SpanLayout:
    """Bit fields of a span FIFO entry: face id, row, first and last pixel, depth-table index."""

    def __init__(self, spec, n_depths: int):
        self.fields = (("id", spec.id_bits), ("row", bits(spec.height - 1)), ("lo", bits(spec.width - 1)),
                       ("hi", bits(spec.width - 1)), ("z0", bits(max(n_depths - 1, 1))))
        self.width = sum(w for _, w in self.fields)

    def pack(self, **values) -> int:
        word, shift = 0, 0
        for name, w in self.fields:
            word |= (int(values[name]) & ((1 << w) - 1)) << shift
            shift += w
        return word

    def unpack(self, sig) -> dict:
        out, shift = {}, 0
        for name, w in self.fields:
            out[name] = sig[shift:shift + w]
            shift += w
        return out


class RasterUnits(Elaboratable):
    """All raster units, their FIFOs, the bank controller and the frame memories of one frame.

    `zs`: the frame's depth table (stored depth codes, hwsim.span_generator.frame_spans order)."""

    def __init__(self, spec, zs):
        self.spec = spec
        U = spec.units
        self.layout = SpanLayout(spec, len(zs))
        self.push = Signal(U)
        self.span_in = Signal(self.layout.width)
        self.up_cause = Signal(2)
        self.clear = Signal()               # reset the registers (a ResetInserter around the design)
        self.drain = Signal()               # after the pass: clocks run on for the writes, stalls not counted
        self.room = Signal(U)
        self.idle = Signal()
        self.now = Signal(CW)
        self.last_done = Signal(CW)
        self.modified = Signal()
        self.seq_mismatch = Signal()        # microcoded: sequencer flags differ from the look-ahead (a bug)
        self.counters = {name: [Signal(CW, name=f"{name.replace('.', '_')}_{u}") for u in range(U)]
                         for name in UNIT_COUNTERS}
        self.bank_counters = {name: Signal(CW, name=name.replace(".", "_")) for name in BANK_COUNTERS}
        n = spec.width * spec.height
        self.z_buffer = Memory(shape=unsigned(spec.z_bits), depth=n, init=[])
        self.previous_z = Memory(shape=unsigned(spec.z_bits), depth=n, init=[])
        self.item_buffer = Memory(shape=unsigned(spec.id_bits), depth=n, init=[])
        self.bank_tables: list = []         # filled at elaboration; cleared by the test bench per pass
        self.zs = Memory(shape=unsigned(spec.z_bits), depth=max(1, len(zs)), init=[int(v) for v in zs])

    def elaborate(self, platform):
        s = self.spec
        m = Module()
        m.submodules.z_buffer = self.z_buffer
        m.submodules.previous_z = self.previous_z
        m.submodules.item_buffer = self.item_buffer
        m.submodules.zs = self.zs
        m.d.sync += self.now.eq(self.now + 1)
        banks = BankTables(m, s, self.now)
        self.bank_tables.extend(banks.table.values())
        last_done = self.last_done
        idle_terms = []
        mismatch = Const(0, 1)
        for u in range(s.units):
            cnt = {name: sig[u] for name, sig in self.counters.items()}
            sf = m.submodules[f"span_fifo{u}"] = Fifo(self.layout.width, s.span_depth)
            ff = m.submodules[f"frag_fifo{u}"] = Fifo(sum(w for _, w in self._frag_fields()), s.frag_depth)
            m.d.comb += [sf.w_en.eq(self.push[u]), sf.w_data.eq(self.span_in), self.room[u].eq(sf.w_rdy)]
            active = self._z_iterator(m, u, sf, ff, cnt)
            idle_terms += [~active, ~sf.r_valid, ~ff.r_valid]
            frag = self._fragment(m, u, ff)
            go, i_f = self._issue(m, u, frag, ff, banks, active | sf.r_valid, cnt)
            last_done = _latest(m, last_done, go, self._reserve(m, u, frag, go, i_f, banks))
            last, seq_check = self._write_delay_line(m, u, frag, go)
            if seq_check is not None:
                mismatch = mismatch | seq_check
            self._write_ports(m, last, cnt)
        banks.write_claims(m)
        m.d.sync += self.last_done.eq(last_done)
        banks.count_busy(m, self.bank_counters)
        with m.If(mismatch):
            m.d.sync += self.seq_mismatch.eq(1)
        idle = Const(1, 1)
        for t in idle_terms:
            idle = idle & t
        m.d.comb += self.idle.eq(idle)
        return m

    def _frag_fields(self) -> tuple:
        """Bit fields of a fragment FIFO entry, low bits first."""
        s = self.spec
        return (("id", s.id_bits), ("px", bits(s.width - 1)), ("py", bits(s.height - 1)), ("z", s.z_bits))

    def _z_iterator(self, m, u, sf, ff, cnt):
        """Unit u's Z iterator: the head span's pixels of the unit, one per clock into the fragment
        FIFO while it has room; the span leaves its FIFO with its last pixel.  Returns `active`
        (a span in hand)."""
        U, W = self.spec.units, self.spec.width
        xw = bits(W - 1) + bits(U)
        fw = bits(max(self.zs.depth - 1, 1)) + bits(U)
        head = self.layout.unpack(sf.r_data)
        active = Signal(name=f"it_active{u}")
        px = Signal(xw, name=f"it_px{u}")
        zi = Signal(fw, name=f"it_zi{u}")
        lo_mod = head["lo"] % U if U > 1 else Const(0)
        first = Mux(lo_mod <= u, u - lo_mod, u + U - lo_mod) if U > 1 else Const(0)
        cur_px = Signal(xw, name=f"it_cur_px{u}")
        cur_zi = Signal(fw, name=f"it_cur_zi{u}")
        m.d.comb += [cur_px.eq(Mux(active, px, head["lo"] + first)), cur_zi.eq(Mux(active, zi, head["z0"] + first))]
        have = active | sf.r_valid
        put = Signal(name=f"it_put{u}")
        m.d.comb += put.eq(have & ff.w_rdy)
        zrd = self.zs.read_port(domain="comb")
        m.d.comb += [zrd.addr.eq(cur_zi), ff.w_en.eq(put),
                     ff.w_data.eq(Cat(head["id"], cur_px[:bits(W - 1)], head["row"], zrd.data))]
        last_px = cur_px + U > head["hi"]
        with m.If(put):
            m.d.sync += [px.eq(cur_px + U), zi.eq(cur_zi + U), active.eq(~last_px)]
            m.d.comb += sf.r_en.eq(last_px)
        with m.Elif(have):
            m.d.sync += [px.eq(cur_px), zi.eq(cur_zi), active.eq(1)]
        _count(m, cnt["zunit.iterator.stall_cycles.fifo_empty"], ~have & ~self.drain)
        _count(m, cnt["zunit.iterator.spans"], ~active & sf.r_valid)
        _count(m, cnt["zunit.iterator.stall_cycles.fifo_full"], have & ~ff.w_rdy)
        _count(m, cnt["zunit.iterator.fragments"], put)
        return active

    def _fragment(self, m, u, ff) -> "HeadFragment":
        """Unit u's head fragment: its fields, its address and bank, the words read (asynchronous
        ports) and the program's condition network on them (the look-ahead)."""
        s, W = self.spec, self.spec.width
        f = {}
        shift = 0
        for name, w in self._frag_fields():
            f[name] = ff.r_data[shift:shift + w]
            shift += w
        addr = Signal(range(W * s.height), name=f"addr{u}")
        m.d.comb += addr.eq(f["py"] * W + f["px"])
        zbr = self.z_buffer.read_port(domain="comb")
        pzr = self.previous_z.read_port(domain="comb")
        m.d.comb += [zbr.addr.eq(addr), pzr.addr.eq(addr)]
        flags = conditions(s.code, f["z"], zbr.data, pzr.data)
        wz, wid = Signal(name=f"wz{u}"), Signal(name=f"wid{u}")
        m.d.comb += [wz.eq(flags["z"]), wid.eq(flags["id"])]
        bank = Signal(range(s.banks_x * s.banks_y), name=f"bank{u}")
        m.d.comb += bank.eq((f["px"] % s.banks_x if s.banks_x > 1 else 0)
                            + (s.banks_x * (f["py"] % s.banks_y) if s.banks_y > 1 else 0))
        return HeadFragment(f["id"], f["z"], addr, bank, zbr.data, pzr.data, wz, wid, flags["mod"])

    def _issue(self, m, u, frag, ff, banks, it_busy, cnt):
        """Unit u's issue stage: one fragment per `issue` clocks when its banks are free; the stall
        and starvation counters.  Returns (go, the item buffer bank's free clock or None)."""
        s = self.spec
        wait = Signal(range(max(s.issue, 1)), name=f"wait{u}")
        ready = wait == 0
        if s.issue > 1:
            with m.If(~ready):
                m.d.sync += wait.eq(wait - 1)
        blocked, kind, i_f = banks.check(m, frag)
        go = Signal(name=f"issue{u}")
        m.d.comb += go.eq(ready & ff.r_valid & ~blocked)
        m.d.comb += ff.r_en.eq(go)
        if s.issue > 1:
            with m.If(go):
                m.d.sync += wait.eq(s.issue - 1)
        starve = ready & ~ff.r_valid & ~self.drain
        _count(m, cnt["zunit.stall_cycles.fifo_empty"], starve)
        _count(m, cnt["zunit.starved_by.iterator"], starve & it_busy)
        for name, cause in (("span_gen", CAUSE_SPAN_GEN), ("setup", CAUSE_SETUP), ("bus", CAUSE_BUS),
                            ("fill_drain", CAUSE_FILL)):
            _count(m, cnt[f"zunit.starved_by.{name}"], starve & ~it_busy & (self.up_cause == cause))
        stall = ready & ff.r_valid & blocked
        _count(m, cnt["zunit.stall_cycles.rmw_turnaround"], stall & kind)
        _count(m, cnt["zunit.stall_cycles.memory_bandwidth"], stall & ~kind)
        _count(m, cnt["zunit.fragments"], go)
        return go, i_f

    def _reserve(self, m, u, frag, go, i_f, banks) -> list:
        """The banks an issued fragment reserves, and until which clock (the cycle level's
        read-modify-write holds).  Returns the clocks its reservations and decision end."""
        s, now = self.spec, self.now
        rd = s.rd_z * 2 if (s.shared and s.reads_pz) else s.rd_z
        rmw = max(rd + s.turn, s.decide)
        wz, wid = frag.wz, frag.wid
        if s.shared:
            z_end = Mux(wz, rmw + s.wr_z + Mux(wid, s.wr_id, 0), Mux(wid, rmw + s.wr_id, rd))
            z_held = wz | wid
        else:
            z_end = Mux(wz, rmw + s.wr_z, rd)
            z_held = wz
        z_new = Signal(CW, name=f"z_new{u}")
        m.d.comb += z_new.eq(now + z_end)
        banks.claim(0, frag.bank, z_new, z_held, go, "memory.z_buffer.busy_cycles", Mux(go, z_end, 0))
        ends = [z_new, now + s.decide]
        if s.reads_pz and not s.shared:
            banks.claim(1, frag.bank, now + s.rd_z, Const(0, 1), go, "memory.previous_z.busy_cycles",
                        Mux(go, s.rd_z, 0))
        if not s.shared:
            start = Mux(i_f > now + s.decide, i_f, now + s.decide)
            i_new = Signal(CW, name=f"i_new{u}")
            m.d.comb += i_new.eq(start + s.wr_id)
            banks.claim(2, frag.bank, i_new, Const(1, 1), go & wid, "memory.item_buffer.busy_cycles",
                        Mux(go & wid, s.wr_id, 0))
            ends.append(Mux(wid, i_new, 0))
        return ends

    def _write_delay_line(self, m, u, frag, go):
        """The write path: a delay line of `decide` clocks from issue to the memory write ports.
        microcoded: the MicroSequencer's flags replace the look-ahead's from clock issue + `issue`
        on.  Returns (the last stage's signals, the look-ahead / sequencer mismatch or None)."""
        s = self.spec
        stages = []
        seq_check = None
        prev = dict(valid=go, wz=frag.wz, wid=frag.wid, mod=frag.mod, addr=frag.addr, z=frag.z, id=frag.id)
        if s.unit == "microcoded":
            seq = m.submodules[f"sequencer{u}"] = MicroSequencer(s.program, s.z_bits, s.word_cycles)
            m.d.comb += [seq.start.eq(go), seq.z.eq(frag.z), seq.zb.eq(frag.zb), seq.pz.eq(frag.pz)]
        widths = dict(valid=1, wz=1, wid=1, mod=1, addr=len(frag.addr), z=s.z_bits, id=s.id_bits)
        for k in range(1, s.decide + 1):
            st = {key: Signal(w, name=f"wp{u}_{k}_{key}") for key, w in widths.items()}
            src = dict(prev)
            if s.unit == "microcoded" and k == s.issue + 1:
                seq_flags = Cat(seq.we_z, seq.we_id, seq.set_mod)
                seq_check = prev["valid"] & (Cat(prev["wz"], prev["wid"], prev["mod"]) != seq_flags)
                src.update(wz=seq.we_z, wid=seq.we_id, mod=seq.set_mod)
            m.d.sync += [st[key].eq(src[key]) for key in st]
            stages.append(st)
            prev = st
        return stages[-1], seq_check

    def _write_ports(self, m, last, cnt):
        """The decided writes of z_buffer, the item buffer and `modified`, and their counters."""
        wpz = self.z_buffer.write_port()
        wpi = self.item_buffer.write_port()
        m.d.comb += [wpz.addr.eq(last["addr"]), wpz.data.eq(last["z"]), wpz.en.eq(last["valid"] & last["wz"]),
                     wpi.addr.eq(last["addr"]), wpi.data.eq(last["id"]), wpi.en.eq(last["valid"] & last["wid"])]
        _count(m, cnt["zunit.z_writes"], last["valid"] & last["wz"])
        _count(m, cnt["zunit.id_writes"], last["valid"] & last["wid"])
        with m.If(last["valid"] & last["mod"]):
            m.d.sync += self.modified.eq(1)


@dataclass(frozen=True)
class HeadFragment:
    """A raster unit's head fragment as the issue stage sees it (Amaranth values)."""
    id: object
    z: object
    addr: object
    bank: object
    zb: object              # z_buffer word read at addr
    pz: object              # previous_z word read at addr
    wz: object              # look-ahead: write z_buffer
    wid: object             # look-ahead: write the item buffer
    mod: object             # look-ahead: set `modified`


class BankTables:
    """The bank controller's state: per set (0 z_buffer, 1 previous_z, 2 item buffer; set 0 alone
    when shared) a table of banks, bit 0 held by a write, bits 1.. the clock the bank is free
    from.  Units claim in unit order within a clock: `view` shows a bank with the claims of the
    units before."""

    def __init__(self, m, spec, now):
        self.spec, self.now = spec, now
        sets = (0,) if spec.shared else (0, 1, 2)
        self.table = {k: Memory(shape=CW + 1, depth=spec.banks_x * spec.banks_y, init=[]) for k in sets}
        for k in sets:
            m.submodules[f"banks{k}"] = self.table[k]
        self.claims = []        # (set, bank, new free clock, new held, claim condition), in unit order
        self.busy = {name: [] for name in BANK_COUNTERS}     # bank-clocks claimed this clock, per unit

    def view(self, m, k, b):
        """(free-from clock, held) of bank b of set k after this clock's earlier claims."""
        rp = self.table[k].read_port(domain="comb")
        m.d.comb += rp.addr.eq(b)
        f, h = rp.data[1:], rp.data[0]
        for k2, b2, f2, h2, c2 in self.claims:
            if k2 == k:
                hit = c2 & (b2 == b)
                f, h = Mux(hit, f2, f), Mux(hit, h2, h)
        return f, h

    def check(self, m, frag):
        """Whether the fragment's banks block its issue, whether by a write's hold (`kind`, the
        read-modify-write turnaround) or by bandwidth, and the item buffer bank's free clock
        (None when shared)."""
        s, now = self.spec, self.now
        zf, zh = self.view(m, 0, frag.bank)
        blk_z = zf > now
        kind = zh
        blocked = blk_z
        i_f = None
        if s.reads_pz and not s.shared:
            pf, ph = self.view(m, 1, frag.bank)
            blk_p = ~blk_z & (pf > now)
            blocked = blocked | blk_p
            kind = Mux(blk_z, zh, ph)
        if not s.shared:
            i_f, ih = self.view(m, 2, frag.bank)
            blk_i = ~blocked & frag.wid & (i_f > now + s.decide)
            kind = Mux(blocked, kind, ih)
            blocked = blocked | blk_i
        return blocked, kind, i_f

    def claim(self, k, bank, free, held, cond, counter, clocks):
        """Reserve bank `bank` of set k until clock `free` when `cond`; `clocks` bank-clocks for `counter`."""
        self.claims.append((k, bank, free, held, cond))
        self.busy[counter].append(clocks)

    def write_claims(self, m):
        for k2, b2, f2, h2, c2 in self.claims:
            wp = self.table[k2].write_port()
            m.d.comb += [wp.addr.eq(b2), wp.data.eq(Cat(h2, f2)), wp.en.eq(c2)]

    def count_busy(self, m, counters):
        for name, terms in self.busy.items():
            if terms:
                m.d.sync += counters[name].eq(counters[name] + sum(terms))


def _latest(m, last_done, go, ends):
    """last_done, moved on to each of `ends` that is later when `go`."""
    for e in ends:
        nxt = Signal(CW)
        m.d.comb += nxt.eq(Mux(go & (e > last_done), e, last_done))
        last_done = nxt
    return last_done


def _count(m, counter, cond):
    with m.If(cond):
        m.d.sync += counter.eq(counter + 1)
