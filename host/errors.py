"""The host's user-error type; the CLI prints any `UserError` as one line, exit status 2."""
from microcode.errors import UserError


class DzsimError(UserError):
    """A user-facing error; its message names the file, key or value and what was expected."""
