"""The host's user-error type; the CLI prints any `UserError` as one line, exit status 2."""
from microcode.errors import UserError


class DzsimError(UserError):
    """A user-facing error; its message names the file, key or value and what was expected."""


def is_interrupt(e: BaseException) -> bool:
    """Ctrl-C: a KeyboardInterrupt, or the SystemError that CPython raises in its place when it arrives while a
    compiled kernel's dispatcher runs (the KeyboardInterrupt is its cause)."""
    return isinstance(e, KeyboardInterrupt) or (isinstance(e, SystemError) and isinstance(e.__cause__, KeyboardInterrupt))


def one_line(e: BaseException) -> str:
    """An error as one line: a user error's message, else its type and message."""
    text = str(e) if isinstance(e, UserError) else f"{type(e).__name__}: {e}"
    return " ".join(text.split()) or type(e).__name__
