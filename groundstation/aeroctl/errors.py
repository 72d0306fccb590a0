"""The one exception type for user errors: the CLI prints it as one line and exits non-zero."""


class UserError(Exception):
    """A mistake in what the user gave (a file, a flag, a value), reported without a traceback.

    The message must name what is wrong, e.g. ``"model file x.toml: [structure]
    pitch_inertia_kg_m2 must be > 0, got -1"``.
    """

    exit_code = 2


class StorageError(UserError):
    """The recording could not be written (disk full, write error): exit code 6. What was written
    before the error stays readable; the message says where and why."""

    exit_code = 6
