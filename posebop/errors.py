"""The one user-error type of the project, and the two kinds of it that say where the bad input lies.

Every problem caused by the user's input (a config key, a dataset file, a results file, a command-line option)
raises :class:`UserError` (or one of its two subclasses here) whose ``str()`` names the file (and line or key)
first. Both CLIs map it to exit code 2 and print it as one line (``posebop.cli.run_command``); anything else
escaping is a bug.
"""


class UserError(ValueError):
    """Bad input: the message names the file, key, line or option at fault. A ValueError, so code that
    catches ValueError keeps working."""


class ConfigError(UserError):
    """A configuration file, preset, profile or ``--set`` value is wrong: ``SOURCE: key.path: problem``
    (``posebop.config``)."""


class BopFormatError(UserError):
    """A BOP file is missing, malformed or inconsistent; the message names the file (and line)."""
