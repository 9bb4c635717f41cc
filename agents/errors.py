"""The CLIs' user errors."""

__all__ = ["CLIError"]


class CLIError(Exception):
    """A user error: the CLIs print it as one line on stderr and exit with code 2."""
