"""The host's user-error type; the CLI prints any `UserError` as one line, exit status 2."""
from microcode.errors import UserError


class DzsimError(UserError):
    """A user-facing error; its message names the file, key or value and what was expected."""


def one_line(e: BaseException) -> str:
    """An error as one line: a user error's message, else its type and message."""
    text = str(e) if isinstance(e, UserError) else f"{type(e).__name__}: {e}"
    return " ".join(text.split()) or type(e).__name__
