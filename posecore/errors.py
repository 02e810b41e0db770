"""The one user-error type of the project, and the kind of it that says a configuration is at fault.

Every problem caused by the user's input (a config key, a dataset file, a results file, a command-line option)
raises :class:`UserError` (or a subclass: :class:`ConfigError`
here, ``posebop.errors.BopFormatError`` for BOP files) whose ``str()`` names the file (and line or key)
first. Both CLIs map it to exit code 2 and print it as one line (``posecore.cli.run_command``); anything else
escaping is a bug.
"""


class UserError(ValueError):
    """Bad input: the message names the file, key, line or option at fault. A ValueError, so code that
    catches ValueError keeps working."""


class ConfigError(UserError):
    """A configuration file, preset, profile or ``--set`` value is wrong: ``SOURCE: key.path: problem``
    (``posecore.config``)."""
