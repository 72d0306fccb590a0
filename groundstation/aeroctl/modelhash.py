"""The rig-model hash: the identity of a rig model file's values, not of its bytes.

Standard library only (the firmware build renders the rig parameters with it).

The hash is the SHA-256 of the model's canonical form: the parsed TOML document as sorted-key
compact JSON (floats by ``repr``, exact round trip; ints stay ints; strings as parsed), after a
fixed domain line. Comments, blank lines, key order and layout are not part of it, so a model
file's comments can change freely; any value change (a number, a name, a description, a key
added or removed) is a new hash. This is what a gain set records as ``[meta] model_sha256``,
what :attr:`aeroctl.model.RigModel.content_sha256` holds, what ``rig_config.h`` / ``.txt``
carry and what the firmware reports in ``status_t.rig_model_hash``.

Gain sets written when the hash was the SHA-256 of the file's bytes are brought to this form by
``aeroctl rehash`` (:mod:`aeroctl.rehash`), which first checks that the model's values
are the ones the set was designed with.
"""

from __future__ import annotations

import hashlib
import json
import tomllib

from .errors import UserError

DOMAIN = b"aeroctl rig model, canonical JSON v1\n"


def _check(obj, where: str):
    """The document with nothing JSON cannot state exactly (TOML dates and times)."""
    if isinstance(obj, dict):
        return {k: _check(v, f"{where}.{k}" if where else k) for k, v in obj.items()}
    if isinstance(obj, list):
        return [_check(v, f"{where}[{i}]") for i, v in enumerate(obj)]
    if isinstance(obj, (bool, int, float, str)):
        return obj
    raise UserError(f"{where}: a {type(obj).__name__} has no place in a rig model file")


def canonical_model_bytes(doc: dict, source: str = "<model>") -> bytes:
    """The canonical form of a parsed rig model document (what the hash covers).

    Parameters
    ----------
    doc : dict
        The parsed TOML document of a rig model file.
    source : str
        What it came from, for error messages.

    Returns
    -------
    bytes
        The domain line, then the document as sorted-key compact ASCII JSON.
    """
    try:
        body = json.dumps(_check(doc, ""), sort_keys=True, separators=(",", ":"), ensure_ascii=True, allow_nan=False)
    except ValueError:
        raise UserError(f"model file {source}: a value is not finite") from None
    except UserError as exc:
        raise UserError(f"model file {source}: {exc}") from None
    return DOMAIN + body.encode()


def parse_model_doc(text: str, source: str = "<model>") -> dict:
    """The parsed TOML document of a rig model file's text.

    Parameters
    ----------
    text : str
        The file's text.
    source : str
        What it came from, for error messages.

    Returns
    -------
    dict
        The document (:class:`UserError` with one line when the text is not TOML).
    """
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise UserError(f"model file {source}: not valid TOML: {exc}") from None


def model_sha256(text: str, source: str = "<model>") -> str:
    """The rig-model hash of a model file's text.

    Parameters
    ----------
    text : str
        A rig model file, whole (comments and layout do not change the result).
    source : str
        Its name, shown in errors.

    Returns
    -------
    str
        64 hex digits: the SHA-256 of :func:`canonical_model_bytes`.
    """
    return model_doc_sha256(parse_model_doc(text, source), source)


def model_doc_sha256(doc: dict, source: str = "<model>") -> str:
    """:func:`model_sha256` for a document the caller has parsed already (model.py, rigcodegen).

    Parameters
    ----------
    doc : dict
        The document as ``tomllib`` returns it.
    source : str
        The file's name in an error.

    Returns
    -------
    str
        The hash as 64 lower-case hex digits.
    """
    return hashlib.sha256(canonical_model_bytes(doc, source)).hexdigest()


def legacy_bytes_sha256(raw: bytes) -> str:
    """The hash gain sets recorded before the canonical form: the SHA-256 of the file's bytes.

    Only :mod:`aeroctl.rehash` still computes it, to recognise such a set.

    Parameters
    ----------
    raw : bytes
        The model file's bytes.

    Returns
    -------
    str
        64 hex digits.
    """
    return hashlib.sha256(raw).hexdigest()
