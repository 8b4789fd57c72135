"""Clock period and per-fragment cost from the program and the config (hwsim.timing, SPEC §7)."""
from __future__ import annotations

import math

import pytest

from hwsim.config import ConfigError, load_config
from hwsim.timing import derive_timing, triangle_bytes
from microcode.assembler import assemble, builtin_program

CLASSIC = builtin_program("classic")
FTB = builtin_program("double_z_front_to_back")
BTF = builtin_program("double_z_back_to_front")


def cfg(preset="ws1991", *sets):
    return load_config(preset, list(sets))


def test_hardwired_compare_stage_sets_the_period_from_the_program():
    c = cfg()
    reg, cmp_, and_, we = (c.get(f"zunit.{k}") for k in ("register_overhead_ns", "compare_ns", "and_delay_ns",
                                                         "write_enable_ns"))
    classic = derive_timing(c, CLASSIC)
    dz = derive_timing(c, FTB)
    assert classic.critical_stage == dz.critical_stage == "compare"
    assert classic.period_ns == pytest.approx(reg + cmp_ + we)
    assert dz.period_ns == pytest.approx(reg + cmp_ + and_ + we)
    assert derive_timing(c, BTF).period_ns == dz.period_ns
    assert classic.issue_interval == dz.issue_interval == 1


def test_two_chained_logic_ops_add_two_and_delays():
    prog = assemble(".order front_to_back\nrdz zb ; rdp pz ; step\nclt c0, z, zb ; cgt c1, z, pz\n"
                    "and c2, c0, c1\nnot c3, c2\nnot c4, c3\nwrz c4 ; wri c4 ; mod c4\n", "chain.mc")
    c = cfg()
    assert derive_timing(c, prog).period_ns == pytest.approx(derive_timing(c, CLASSIC).period_ns
                                                             + 3 * c.get("zunit.and_delay_ns"))


def test_and_delay_zero_gives_the_classic_period():
    c = cfg("ws1991", "zunit.and_delay_ns=0")
    assert derive_timing(c, FTB).period_ns == derive_timing(c, CLASSIC).period_ns


def test_pipelined_and_keeps_the_classic_period_and_adds_a_cycle_of_latency():
    plain = cfg()
    piped = cfg("ws1991", "zunit.pipelined_and=true")
    t0, t1 = derive_timing(plain, FTB), derive_timing(piped, FTB)
    assert t1.period_ns == derive_timing(plain, CLASSIC).period_ns < t0.period_ns
    assert "logic" in t1.stages and "logic" not in t0.stages
    assert t1.decision_latency == t0.decision_latency + 1
    assert t1.fragment_latency == t0.fragment_latency + 1
    # the classic program has no logic op: nothing moves
    assert derive_timing(piped, CLASSIC) == derive_timing(plain, CLASSIC)


def test_pipelined_and_stage_sets_the_period_when_it_is_slowest():
    c = cfg("ws1991", "zunit.pipelined_and=true", "zunit.and_delay_ns=30")
    t = derive_timing(c, FTB)
    assert t.critical_stage == "logic"
    assert t.period_ns == pytest.approx(c.get("zunit.register_overhead_ns") + 30 + c.get("zunit.write_enable_ns"))


def test_and_delay_sweep_period_is_non_decreasing():
    periods = [derive_timing(cfg("ws1991", f"zunit.and_delay_ns={d}"), FTB).period_ns
               for d in (0, 1, 2.5, 5, 6.5, 10, 20)]
    assert periods == sorted(periods) and periods[-1] > periods[0]


def test_microcoded_cycles_per_fragment_are_the_words():
    c = cfg("ws1991_microcoded")
    assert derive_timing(c, CLASSIC).word_cycles == (1, 1, 1)
    assert derive_timing(c, CLASSIC).cycles_per_fragment == 3
    assert derive_timing(c, FTB).cycles_per_fragment == 4
    assert derive_timing(c, FTB).period_ns == pytest.approx(1e9 / c.get("microcode.clock_hz"))
    assert derive_timing(c, FTB).critical_stage == "microsequencer"


def test_microcoded_resource_limits_split_words():
    one_cmp = derive_timing(cfg("ws1991_microcoded", "microcode.comparators=1"), FTB)
    assert one_cmp.word_cycles == (1, 2, 1, 1)
    shared_port = derive_timing(cfg("ws1991_microcoded", "microcode.previous_z_ports=0"), FTB)
    assert shared_port.word_cycles == (2, 1, 1, 1)
    assert derive_timing(cfg("ws1991_microcoded", "microcode.previous_z_ports=0"), CLASSIC).word_cycles == (1, 1, 1)


def test_memory_cycles_round_up_to_whole_clocks():
    c = cfg()
    t = derive_timing(c, CLASSIC, 24)
    p = t.period_ns
    assert t.read_cycles_z == math.ceil(c.get("memory.read_ns") / p)
    assert t.read_latency == math.ceil(c.get("memory.read_latency_ns") / p)
    assert t.turnaround == math.ceil(c.get("memory.rmw_turnaround_ns") / p)
    # a 32-bit word over a 16-bit bank takes two beats
    narrow = derive_timing(cfg("ws1991", "memory.bank_width_bits=16"), CLASSIC, 32)
    assert narrow.read_cycles_z == 2 * t.read_cycles_z


def test_triangle_and_readback_bytes():
    assert triangle_bytes(cfg("ws1991", "host.triangle_bytes=0")) == 76
    assert triangle_bytes(cfg()) == 40
    assert derive_timing(cfg(), CLASSIC, 24).readback_bytes(64, 32) == 64 * 32 * (3 + 3)
    assert derive_timing(cfg("ws1991", "host.readback_z=false"), CLASSIC, "float").readback_bytes(64, 32) == 64 * 32 * 3
    assert derive_timing(cfg("ws1991", "memory.id_bits=32"), CLASSIC, 16).readback_bytes(10, 10) == 100 * (4 + 2)
    assert derive_timing(cfg("ws1991", "memory.id_bits=32"), CLASSIC, "float").readback_bytes(10, 10) == 100 * (4 + 4)


@pytest.mark.parametrize("override, words", [
    ("zunit.no_such_key=1", "unknown hardware key"),
    ("setup.fifo_depth=0", "out of range"),
    ("zunit.fragment_fifo_depth=0", "out of range"),
    ("host.bus_bytes_per_s=0", "out of range [1000, 1e+15]"),
    ("memory.read_ns=0", "out of range [0.001, 1000000]"),
    ("memory.id_bits=7", "out of range"),
    ("zunit.pixels_per_clock=1.5", "out of range"),
    ("unit=\"vector\"", "expected"),
])
def test_bad_configs_are_one_line_config_errors(override, words):
    with pytest.raises(ConfigError) as e:
        load_config("ws1991", [override])
    msg = str(e.value)
    assert words in msg and "\n" not in msg


def test_presets_load_and_satisfy_the_schema():
    for name in ("ws1991", "ws1991_microcoded", "modern"):
        c = load_config(name)
        assert c.name == name
        derive_timing(c, FTB)


def _one_fragment_cycles(preset, program, sets):
    """Pass cycles of a scene of one triangle covering one pixel (the drain is the pass's tail)."""
    import numpy as np
    from hwsim.setup import TRIANGLE_DTYPE
    from hwsim.unit import make_unit
    c = cfg(preset, *sets)
    tri = np.zeros(1, TRIANGLE_DTYPE)
    tri["x"] = [[10.2, 11.0, 10.2]]
    tri["y"] = [[10.2, 10.2, 11.0]]
    tri["z"] = 0.5
    tri["id"] = 1
    unit = make_unit("cycle", c, program, 32, 32, 24)
    unit.load_faces(tri)
    r = unit.start_pass()
    assert r.fragments == 1 and r.z_writes == 1
    return r.cycles, derive_timing(c, program)


@pytest.mark.parametrize("preset", ["ws1991", "ws1991_microcoded", "modern"])
@pytest.mark.parametrize("program", [CLASSIC, FTB])
def test_fragment_latency_is_the_cycle_levels_drain(preset, program):
    """A writing fragment's last write ends fragment_latency clocks after its issue: the pass of one
    fragment takes the same front-end clocks plus fragment_latency whatever the memory timing."""
    memory = [(), ("memory.rmw_turnaround_ns=0",), ("memory.rmw_turnaround_ns=400",), ("memory.read_latency_ns=10",),
              ("memory.read_latency_ns=400",), ("memory.write_ns=120",), ("memory.read_ns=300",),
              ("memory.shared_banks=true",), ("memory.shared_banks=false",)]
    fronts = set()
    for sets in memory:
        cycles, timing = _one_fragment_cycles(preset, program, sets)
        fronts.add(cycles - timing.fragment_latency)
    assert len(fronts) == 1


def test_fragment_latency_of_the_presets():
    # hardwired classic: read 2, turnaround 1, decision 4 + 1, write 2: max(3, 5) + 2
    assert derive_timing(cfg("ws1991"), CLASSIC).fragment_latency == 7
    # microcoded classic: read 2, turnaround 1, decision 3 + the compare and write words, write 2
    assert derive_timing(cfg("ws1991_microcoded"), CLASSIC).fragment_latency == 7
    # modern double Z on shared banks: reads 2 x 5, turnaround 2, decision 9; Z and id writes 5 + 5
    assert derive_timing(cfg("modern"), FTB).fragment_latency == 22
