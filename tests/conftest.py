"""Fixtures shared by every test folder: the ``aeroctl`` command line run in this process."""

from __future__ import annotations

import subprocess

import pytest

from aeroctl.paths import REPO_ROOT


@pytest.fixture
def cli(monkeypatch, capsys):
    """Run ``aeroctl ARGS`` in this process: ``cli(*args, env=None, unset=(), ops=False)``.

    The verb goes through the console script's own ``main(argv)`` (``aeroctl.cli``, or with
    ``ops=True`` the ops-only ``aeroctl.ops.cli`` that the operator's terminals use), from the
    repository root, with ``env`` set and the names in ``unset`` removed for the call. A test
    of argument handling then costs milliseconds instead of a new interpreter's imports.

    Returns
    -------
    subprocess.CompletedProcess
        ``returncode`` (what the process would exit with: ``main``'s value or argparse's
        ``SystemExit`` code), ``stdout`` and ``stderr`` as text.
    """
    from aeroctl import cli as full
    from aeroctl.ops import cli as ops_cli

    def run(*args, env=None, unset=(), ops=False) -> subprocess.CompletedProcess:
        argv = [str(a) for a in args]
        with monkeypatch.context() as m:
            m.chdir(REPO_ROOT)
            for name in unset:
                m.delenv(name, raising=False)
            for name, value in (env or {}).items():
                m.setenv(name, value)
            capsys.readouterr()
            try:
                rc = (ops_cli.main if ops else full.main)(argv)
            except SystemExit as exc:
                rc = exc.code if isinstance(exc.code, int) else (0 if exc.code is None else 1)
            out, err = capsys.readouterr()
        return subprocess.CompletedProcess(["aeroctl", *argv], rc, out, err)

    return run
