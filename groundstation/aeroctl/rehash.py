"""Bring a gain set's recorded rig-model hash to the canonical form, after checking its values.

A gain set records the rig model it was designed with as ``[meta] model_sha256``. That hash
used to be the SHA-256 of the model file's bytes; it is now the hash of the model's values
(:mod:`aeroctl.modelhash`). :func:`rehash_gainset` rewrites the recorded hash of a set only when
it can show that the values the set was designed with are the model's values now:

* the recorded hash is the canonical hash of the model file as it is now: nothing to do;
* or it is the byte or canonical hash of the model file as it is now, or of ``previous`` (a
  copy of the model file as it was, e.g. ``git show REV:gains/models/nata-1997.toml``), and
  that file's values are the current file's values: the set is rewritten with the canonical
  hash (and its content hash recomputed: the rest of its bytes stay as they are);
* otherwise (the values changed, or the recorded hash is of no file given) it refuses, naming
  why: such a set has to be designed again.
"""

from __future__ import annotations

import os
import tempfile
from pathlib import Path

from .errors import UserError
from .fileio import read_text_file
from .modelhash import legacy_bytes_sha256, model_doc_sha256, parse_model_doc


def _model_path(gs) -> Path:
    from .paths import REPO_ROOT

    mp = Path(gs.meta["model_file"])
    return mp if mp.is_absolute() else REPO_ROOT / mp


def _replace_once(text: str, old: str, new: str, where: str) -> str:
    if text.count(old) != 1:
        raise UserError(f"{where}: expected one {old!r}, found {text.count(old)}")
    return text.replace(old, new)


def rehash_gainset(path: str | Path, previous: str | Path | None = None, dry_run: bool = False) -> tuple[str, str]:
    """Rewrite a set's recorded rig-model hash as the canonical one, after checking its values.

    Parameters
    ----------
    path : str or os.PathLike
        The gain-set file; rewritten in place (atomically, only ``model_sha256`` and the
        content hash change) when its recorded hash is not the canonical one.
    previous : str or os.PathLike or None
        The model file as the set was designed with it, when the file it names has been edited
        since (its comments, say).
    dry_run : bool
        Check only; write nothing.

    Returns
    -------
    tuple of str
        (recorded hash, canonical hash); equal when the set was current. A set whose model
        values changed, or whose recorded hash is of no file given, is :class:`UserError`.
    """
    from .gainset import content_hash, parse_gainset

    src = str(path)
    text = read_text_file(path, "gain set")
    gs = parse_gainset(text, src)
    mp = _model_path(gs)
    cur_text = read_text_file(mp, "model file")
    cur_doc = parse_model_doc(cur_text, str(mp))
    want = model_doc_sha256(cur_doc, str(mp))
    recorded = gs.meta["model_sha256"]
    if recorded == want:
        return recorded, want
    candidates = [(str(mp), cur_text, cur_doc)]
    if previous is not None:
        prev_text = read_text_file(previous, "model file")
        candidates.append((str(previous), prev_text, parse_model_doc(prev_text, str(previous))))
    for name, t, doc in candidates:
        canon = model_doc_sha256(doc, name)
        if recorded not in (legacy_bytes_sha256(t.encode()), canon):
            continue
        if canon != want:
            raise UserError(
                f"gain set {src}: designed with the values of {name}, which differ from "
                f"{mp} now (rig-model hash {canon[:16]} vs {want[:16]}): design it again"
            )
        break
    else:
        given = " or --was" if previous is not None else "; give --was with the model file it was designed with"
        raise UserError(
            f"gain set {src}: its model_sha256 {recorded[:16]} is the hash of neither "
            f"{mp}{given} (bytes or values): its values cannot be checked"
        )
    if dry_run:
        return recorded, want
    new = _replace_once(text, f'model_sha256 = "{recorded}"', f'model_sha256 = "{want}"', src)
    import tomllib

    old_content = gs.content_sha256
    new = _replace_once(
        new, f'content_sha256 = "{old_content}"', f'content_sha256 = "{content_hash(tomllib.loads(new))}"', src
    )
    parse_gainset(new, src)  # never write a file the loader would refuse
    p = Path(path)
    fd, tmp = tempfile.mkstemp(prefix=f".{p.name}.", suffix=".tmp", dir=p.parent)
    try:
        with os.fdopen(fd, "w") as f:
            f.write(new)
        os.replace(tmp, p)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    return recorded, want
