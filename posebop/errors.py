"""The kind of user error that says a BOP file (or one of the project's own files beside it) is at fault."""

from posecore.errors import UserError


class BopFormatError(UserError):
    """A BOP file is missing, malformed or inconsistent; the message names the file (and line)."""
