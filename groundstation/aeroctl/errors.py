"""The one exception type for user errors: the CLI prints it as one line and exits non-zero."""


class UserError(Exception):
    """A mistake in what the user gave (a file, a flag, a value), reported without a traceback.

    The message must name what is wrong, e.g. ``"model file x.toml: [structure]
    pitch_inertia_kg_m2 must be > 0, got -1"``.
    """

    exit_code = 2


def read_user_text(path, what: str) -> str:
    """The text of a file the user named, or a one-line :class:`UserError` naming it.

    Parameters
    ----------
    path : str or os.PathLike
        The file.
    what : str
        What the file is, the start of the message (``"model file"``, ``"gain set"``).

    Returns
    -------
    str
        The file's text.
    """
    from .fileio import read_text_file  # folders, devices, huge or binary files: one line

    return read_text_file(path, what)


class StorageError(UserError):
    """The recording could not be written (disk full, write error): exit code 6. What was written
    before the error stays readable; the message says where and why."""

    exit_code = 6
