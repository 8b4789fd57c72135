"""RTL level of the unit: the datapath in Amaranth HDL, simulated with Amaranth's simulator and
synthesized with Yosys / nextpnr (hwsim/README.md, "RTL level").

Amaranth and the YoWASP tools are the optional extra `rtl` (`pip install -e '.[rtl]'`); this
package imports without them, and `require()` says how to install them when a command needs them.
"""
from __future__ import annotations

import importlib.util

from microcode.errors import UserError


class RtlError(UserError):
    """The RTL level cannot run this (missing tools, a scene or config it does not model)."""


def available(*modules: str) -> bool:
    """Whether the named modules (default: amaranth) can be imported."""
    return all(importlib.util.find_spec(m) is not None for m in (modules or ("amaranth",)))


def require(*modules: str) -> None:
    """Raise RtlError naming the extra to install when a module of the RTL toolchain is missing."""
    missing = [m for m in (modules or ("amaranth",)) if importlib.util.find_spec(m) is None]
    if missing:
        raise RtlError(f"the RTL level needs {', '.join(missing)}: pip install -e '.[rtl]'")
