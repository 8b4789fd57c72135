"""Base of every user-facing error in dzsim (host, hwsim and microcode errors derive from it).

The command line prints such an error's message as one line and exits with status 2.
"""


class UserError(Exception):
    """A mistake in the user's input; the message names the file, key or value and what was expected."""
