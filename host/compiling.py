"""Compiled code: the time numba spends loading kernels from its disk cache (or compiling them), and the
notice a command prints while it compiles (README, "Install").

numba compiles a kernel on its first call for a signature and keeps the machine code in its cache
(`__pycache__` beside the sources, or NUMBA_CACHE_DIR); later processes load it from there.  Both go
through numba's compiler lock, whose events `KernelClock` times; the "numba:compile" event fires only
when a kernel is really compiled (a cache miss), so `CompileNotice` speaks exactly when the cache is cold.
"""
from __future__ import annotations

import contextlib
import sys
import time

from numba.core import event


class KernelClock(event.Listener):
    """Seconds spent holding (or waiting for) numba's compiler lock: loading kernels from the cache or compiling
    them.  Nested acquisitions count once; `seconds` only grows."""

    def __init__(self):
        self.depth, self.seconds, self._since = 0, 0.0, 0.0

    def on_start(self, ev):
        if self.depth == 0:
            self._since = time.perf_counter()
        self.depth += 1

    def on_end(self, ev):
        self.depth -= 1
        if self.depth == 0:
            self.seconds += time.perf_counter() - self._since


KERNEL_CLOCK = KernelClock()
event.register("numba:compiler_lock", KERNEL_CLOCK)


class CompileNotice(event.Listener):
    """While numba compiles kernels (a fresh install, or sources changed): one status line on stderr, redrawn
    with the kernels compiled so far and the one being compiled, cleared between kernels (so the command's own
    lines print clean), then one line with the total when the command ends."""

    def __init__(self, stream=None):
        self.stream = sys.stderr if stream is None else stream
        self.depth, self.done, self.t0, self.current = 0, 0, None, ""

    def on_start(self, ev):
        if self.depth == 0:
            self.t0 = time.perf_counter() if self.t0 is None else self.t0
            d = ev.data["dispatcher"].py_func
            self.current = f"{d.__module__.rsplit('.', 1)[-1]}.{d.__qualname__.removesuffix('__serial')}"
            self._line(f"{self.done} done, now {self.current}")
        self.depth += 1

    def on_end(self, ev):
        self.depth -= 1
        if self.depth == 0:
            self.done += 1
            self.stream.write("\r\x1b[K")        # the line cleared between kernels, for the command's own output
            self.stream.flush()

    def _line(self, text: str) -> None:
        seconds = time.perf_counter() - self.t0
        self.stream.write(f"\rdzsim: compiling kernels (once, then cached): {text} [{seconds:.0f} s]\x1b[K")
        self.stream.flush()

    def close(self) -> None:
        if self.done:
            self.stream.write(f"dzsim: compiled {self.done} kernel{'s' if self.done != 1 else ''} in "
                              f"{time.perf_counter() - self.t0:.0f} s "
                              "(once; later commands load them from the cache)\n")
            self.stream.flush()


@contextlib.contextmanager
def compile_notice(enabled: bool | None = None, stream=None):
    """A `CompileNotice` for the block, when `enabled` (None: when stderr is a terminal, as the progress line)."""
    stream = sys.stderr if stream is None else stream
    if not (stream.isatty() if enabled is None else enabled):
        yield None
        return
    notice = CompileNotice(stream)
    event.register("numba:compile", notice)
    try:
        yield notice
    finally:
        event.unregister("numba:compile", notice)
        notice.close()
