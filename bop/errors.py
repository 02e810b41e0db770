"""Errors raised when files do not follow the BOP format."""


class BopFormatError(ValueError):
    """A BOP file is missing, malformed or inconsistent; the message names the file (and line)."""
