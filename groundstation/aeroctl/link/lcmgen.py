"""Find the LCM Python modules generated from ``protocol/*.lcm``, generating them if needed.

The generated package ``aeroctl_msgs`` lives under ``build/gen/lcm_py`` and is never
committed. :func:`ensure_lcm_py` runs ``lcm-gen`` when the package is missing or was made
from other ``.lcm`` sources (a content hash of the sources is stored beside it), then puts
the folder on ``sys.path``, so the CLI works without a prior ``make`` step.
"""

from __future__ import annotations

import hashlib
import os
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

from ..errors import UserError
from ..paths import GEN_DIR, REPO_ROOT

PROTOCOL_DIR = REPO_ROOT / "protocol"
LCM_PY_DIR = GEN_DIR / "lcm_py"
LCM_PACKAGE = "aeroctl_msgs"
_STAMP = ".sources.sha256"


def lcm_sources() -> list[Path]:
    """The ``.lcm`` type files, sorted by name.

    Returns
    -------
    list of Path
        The files under ``protocol/``; a :class:`UserError` when there are none.
    """
    files = sorted(PROTOCOL_DIR.glob("*.lcm"))
    if not files:
        raise UserError(f"no LCM types found under {PROTOCOL_DIR}")
    return files


def sources_digest() -> str:
    """SHA-256 over the names and contents of the ``.lcm`` files (staleness check).

    Returns
    -------
    str
        Hex digest.
    """
    h = hashlib.sha256()
    for f in lcm_sources():
        h.update(f.name.encode() + b"\0" + f.read_bytes() + b"\0")
    return h.hexdigest()


def lcm_gen_executable() -> str:
    """Path of ``lcm-gen``: the one beside the running interpreter (the venv), else PATH.

    Returns
    -------
    str
        The executable; a :class:`UserError` when there is none.
    """
    beside = Path(sys.executable).parent / "lcm-gen"
    if beside.exists():
        return str(beside)
    found = shutil.which("lcm-gen")
    if not found:
        raise UserError("lcm-gen not found: run 'make setup' (the lcm wheel provides it)")
    return found


def ensure_lcm_py(out_dir: Path = LCM_PY_DIR) -> Path:
    """Make sure ``aeroctl_msgs`` is generated and current under ``out_dir``; add it to sys.path.

    Parameters
    ----------
    out_dir : Path
        Where the generated package lives (default ``build/gen/lcm_py``).

    Returns
    -------
    Path
        The folder that holds the ``aeroctl_msgs`` package.
    """
    digest = sources_digest()
    stamp = out_dir / _STAMP
    if not (
        stamp.exists() and stamp.read_text().strip() == digest and (out_dir / LCM_PACKAGE / "__init__.py").exists()
    ):
        out_dir.parent.mkdir(parents=True, exist_ok=True)
        # Generate beside the target and swap in, so a concurrent reader never sees half.
        tmp = Path(tempfile.mkdtemp(prefix="lcm_py.", dir=out_dir.parent))
        try:
            cmd = [lcm_gen_executable(), "-p", "--ppath", str(tmp), *map(str, lcm_sources())]
            res = subprocess.run(cmd, capture_output=True, text=True)
            if res.returncode != 0:
                raise UserError(f"lcm-gen failed: {(res.stderr or res.stdout).strip()}")
            (tmp / _STAMP).write_text(digest + "\n")
            old = None
            if out_dir.exists():
                old = Path(tempfile.mkdtemp(prefix="lcm_py.old.", dir=out_dir.parent))
                os.replace(out_dir, old / "x")
            os.replace(tmp, out_dir)
            if old is not None:
                shutil.rmtree(old, ignore_errors=True)
        finally:
            if tmp.exists():
                shutil.rmtree(tmp, ignore_errors=True)
    path = str(out_dir)
    if path not in sys.path:
        sys.path.insert(0, path)
    return out_dir


_MSGS = None


def import_msgs():
    """Return the generated ``aeroctl_msgs`` module (generating it first if needed).

    The staleness check hashes every ``.lcm`` file, so it runs once per process: the bridge
    and logger ask for message classes on every frame (a re-hash per frame cost 820 of its
    895 us).

    Returns
    -------
    module
        ``aeroctl_msgs``.
    """
    global _MSGS
    if _MSGS is None:
        ensure_lcm_py()
        import importlib

        _MSGS = importlib.import_module(LCM_PACKAGE)
    return _MSGS
