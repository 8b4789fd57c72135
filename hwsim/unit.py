"""The fidelity levels behind one interface (`hwsim.base.Unit`), and the factory that picks one by name.

  functional  (hwsim.base) images only (truth-table peel, no timing)
  layers      (hwsim.layers) the same layers from one per-pixel sort, no timing
  analytic    (hwsim.analytic) the functional images plus cycles from event-time recurrences
  cycle       (hwsim.pipeline) the program executed per fragment in a cycle-by-cycle pipeline
  auto:T      (hwsim.auto) analytic, checked on sampled passes against cycle; cycle when off by > T
  sampled:E   (hwsim.sampled) cycle on a sample of passes, the rest estimated from exact per-pass counts (95 % CI
              half-width E)
  rtl         (hwsim.rtl.unit) the raster units as Amaranth RTL in Amaranth's simulator (small scenes)
so the host drives any of them the same way.  Each level registers itself in `hwsim.base.LEVELS`;
`make_unit` imports the level's module and looks the name up.
"""
from __future__ import annotations

import importlib
import tomllib
from pathlib import Path

from hwsim.base import LEVELS, PassResult, Unit  # noqa: F401  (PassResult, Unit: the driver's interface)
from hwsim.config import HardwareConfig
from microcode.assembler import Program

# The module that registers each level (imported when the level is first asked for).
MODULES = {"functional": "hwsim.base", "layers": "hwsim.layers", "analytic": "hwsim.analytic",
           "cycle": "hwsim.pipeline", "auto": "hwsim.auto", "sampled": "hwsim.sampled", "rtl": "hwsim.rtl.unit"}

FIDELITIES = ("functional", "layers", "analytic", "cycle")
# Not in FIDELITIES (the levels every scene can use): rtl, which takes small integer-depth scenes.
RESTRICTED_FIDELITIES = ("rtl",)


def make_unit(fidelity: str, config: HardwareConfig, program: Program, width: int, height: int,
              z_bits, subpixel_bits: int = 16) -> Unit:
    """The unit at a fidelity level (functional | layers | analytic | cycle | rtl), or "auto:T": the
    analytic level checked against the cycle level on sampled passes, falling back to the cycle
    level when a sampled pass is off by more than T (relative; hwsim.auto), or "sampled[:E]": the cycle
    level on a sample of the passes, the rest estimated to a 95 % interval of half-width E (hwsim.sampled)."""
    name, colon, option = fidelity.partition(":")
    if name not in MODULES or (name == "auto") != bool(colon) and name != "sampled" or (colon and not option):
        raise ValueError(f"unknown fidelity {fidelity!r}; expected one of "
                         f"{', '.join(FIDELITIES + RESTRICTED_FIDELITIES)}, sampled[:E]")
    module = importlib.import_module(MODULES[name])
    cls = LEVELS[name]
    if name == "auto":
        return cls(config, program, width, height, z_bits, subpixel_bits, tolerance=float(option))
    if name == "sampled":
        target = module.parse_target(option) if colon else module.DEFAULT_TARGET
        return cls(config, program, width, height, z_bits, subpixel_bits, target=target)
    return cls(config, program, width, height, z_bits, subpixel_bits)


def is_sampled(fidelity: str) -> bool:
    """Whether `fidelity` names the sampled level ("sampled" or "sampled:E")."""
    return fidelity.partition(":")[0] == "sampled"


def fidelity_levels() -> dict:
    """hwsim/fidelity.toml: each level's image exactness and cycle error bound, cheapest first."""
    with open(Path(__file__).resolve().parent / "fidelity.toml", "rb") as f:
        return tomllib.load(f)


def choose_fidelity(needs_timing: bool, unit_kind: str, tolerance: float) -> str:
    """`auto`: the cheapest level giving images; when timed, cycles within `tolerance` (relative).

    Timed, the stated bounds of hwsim/fidelity.toml can only rule a level out: the analytic level
    is used as "auto:<tolerance>" (checked against the cycle level on sampled passes, hwsim.auto)
    when its bound is within the tolerance, else the cycle level runs."""
    if not needs_timing:
        return next(iter(fidelity_levels()))
    bound = fidelity_levels()["analytic"]["cycles_error"].get(unit_kind)
    if bound is not None and bound <= tolerance:
        return f"auto:{tolerance!r}"
    return "cycle"
