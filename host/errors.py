"""The host's user-error type; the CLI prints any `UserError` as one line, exit status 2."""
import contextlib
import signal
import sys
import threading

from microcode.errors import UserError

_SIGINT = {"seen": False}


class DzsimError(UserError):
    """A user-facing error; its message names the file, key or value and what was expected."""


@contextlib.contextmanager
def noting_sigint():
    """While a command runs in the main thread: Ctrl-C raises KeyboardInterrupt, as Python's own handler does, and
    is remembered, so that what numba makes of it still counts as an interrupt (`is_interrupt`); a
    KeyboardInterrupt that Python cannot raise (in llvmlite's ctypes callbacks) is not printed.  An ignored
    SIGINT stays ignored."""
    if threading.current_thread() is not threading.main_thread() or \
            signal.getsignal(signal.SIGINT) is signal.SIG_IGN:
        yield
        return

    def seen(signum, frame):
        _SIGINT["seen"] = True
        raise KeyboardInterrupt

    def unraisable(u):
        if not isinstance(u.exc_value, KeyboardInterrupt):
            old_hook(u)

    _SIGINT["seen"] = False
    old, old_hook = signal.signal(signal.SIGINT, seen), sys.unraisablehook
    sys.unraisablehook = unraisable
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, old)
        sys.unraisablehook = old_hook


def is_interrupt(e: BaseException) -> bool:
    """Ctrl-C: a KeyboardInterrupt; the SystemError that CPython raises in its place when it arrives while a
    compiled kernel's dispatcher runs (the KeyboardInterrupt is its cause); or any error after `noting_sigint` saw
    Ctrl-C (numba's compiler, interrupted mid-way, raises a RuntimeError of its own)."""
    return (isinstance(e, KeyboardInterrupt) or _SIGINT["seen"]
            or (isinstance(e, SystemError) and isinstance(e.__cause__, KeyboardInterrupt)))


def one_line(e: BaseException) -> str:
    """An error as one line: a user error's message, else its type and message."""
    text = str(e) if isinstance(e, UserError) else f"{type(e).__name__}: {e}"
    return " ".join(text.split()) or type(e).__name__
