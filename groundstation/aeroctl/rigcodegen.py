"""Render the firmware's rig parameters (``app_rig_t``, firmware/core/app.h) from a rig model
file and the policy table (``gains/policy.toml``, :mod:`aeroctl.policy`).

Standard library only (the firmware build runs it). Two outputs, both deterministic and the
same for every board (board-specific facts, crystal, pins, flash layout, are the boards'):

* ``rig_config.h``: ``static const app_rig_t app_rig_config = {...};`` for builds that compile
  the rig in (STM32), banner with the rig-model hash, floats ``%.9g``, no timestamp;
* ``rig_config.txt``: the ``key = value`` form host programs parse at run time with
  ``app_rig_parse()`` (``aeroctl-fw --rig FILE``, ``aeroctl-sim --rig FILE``).

Both carry the **rig-model hash**, the SHA-256 of the model's canonical values
(:mod:`aeroctl.modelhash`; what a gain set records as ``[meta] model_sha256`` and
:attr:`aeroctl.model.RigModel.content_sha256` computes), which the firmware reports in
``status_t``, so ``aeroctl upload``/``arm`` and the firmware's commit refuse a set designed for
another rig. A comment edit in the model file leaves it unchanged.

Usage: ``python -m aeroctl.rigcodegen MODEL.toml OUT_DIR [POLICY.toml]`` (writes both files).
"""

from __future__ import annotations

import math
import sys
from pathlib import Path

from .errors import UserError
from .modelhash import model_doc_sha256
from .policy import POLICY_FILE, UNITS as POLICY_UNITS, read_policy

# app_rig_t field -> (model-file table, key); the order is the struct's.
FIELDS = (
    ("plunge_m_per_count", "encoders", "plunge_m_per_count"),
    ("pitch_counts_per_rev", "encoders", "pitch_counts_per_rev"),
    ("servo_travel_deg", "servo", "travel_deg"),
    ("servo_rate_limit_rad_per_s", "servo", "rate_limit_rad_per_s"),
    ("servo_command_resolution_deg", "servo", "command_resolution_deg"),
    ("servo_pwm_frame_hz", "servo", "pwm_frame_hz"),
    ("servo_pulse_neutral_us", "servo", "pulse_neutral_us"),
    ("servo_pulse_us_per_deg", "servo", "pulse_us_per_deg"),
    ("plunge_travel_m", "limits", "plunge_travel_m"),
    ("pitch_travel_deg", "limits", "pitch_travel_deg"),
    ("stall_positive_deg", "limits", "stall_positive_deg"),
    ("stall_negative_deg", "limits", "stall_negative_deg"),
)
NAME_BYTES = 32
HASH_BYTES = 32


def read_rig(path: str | Path) -> tuple[str, dict, str]:
    """The firmware's rig parameters from a rig model file (the whole file is validated).

    Parameters
    ----------
    path : str or Path
        The rig model file (``gains/models/NAME.toml``).

    Returns
    -------
    name : str
        The model's ``[meta] name``.
    values : dict of str to float
        Each ``app_rig_t`` field of :data:`FIELDS`, positive and finite.
    rig_hash : str
        The rig-model hash (hex) of the model's values: what the firmware reports and a gain set names.
    """
    p = Path(path)
    from .fileio import parse_toml, read_bytes_file

    from .model import parse_model  # the whole model file is validated, not just the rig keys

    raw = read_bytes_file(p, "rig model", 4 << 20)
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError:
        raise UserError(f"rig model {p}: not UTF-8 text (a binary file?)") from None
    parse_model(text, str(p))
    doc = parse_toml(text, f"rig model {p}")
    name = doc.get("meta", {}).get("name")
    if not isinstance(name, str) or not name or len(name.encode()) >= NAME_BYTES or "\n" in name:
        raise UserError(f"rig model {p}: [meta] name must be a non-empty string of < {NAME_BYTES} bytes")
    vals = {}
    for field, table, key in FIELDS:
        v = doc.get(table, {}).get(key)
        if isinstance(v, bool) or not isinstance(v, (int, float)):
            raise UserError(f"rig model {p}: [{table}] {key} missing or not a number")
        if not (math.isfinite(v) and v > 0):
            raise UserError(f"rig model {p}: [{table}] {key} must be positive and finite, got {v}")
        vals[field] = float(v)
    return name, vals, model_doc_sha256(doc, str(p))


def _c_string(s: str) -> str:
    return '"' + s.replace("\\", "\\\\").replace('"', '\\"') + '"'


def _c_float(v: float) -> str:
    """A C float literal, "%.9g" (round-trips float32) with a point or exponent before the f."""
    t = f"{v:.9g}"
    if not any(c in t for c in ".en"):
        t += ".0"
    return t + "f"


def render_header(path: str | Path, policy: str | Path = POLICY_FILE) -> str:
    """The text of ``rig_config.h``: the rig's parameters and the policy table as the
    firmware's ``app_rig_t`` initialiser, with the rig-model hash.

    Parameters
    ----------
    path : str or Path
        The rig model file (:func:`read_rig`).
    policy : str or Path
        The policy table (default ``gains/policy.toml``).

    Returns
    -------
    str
        The header, naming the model file, its hash and the policy file in its first comment.
    """
    name, vals, sha = read_rig(path)
    pol = read_policy(policy)
    hash_init = ", ".join(f"0x{b:02x}" for b in bytes.fromhex(sha))
    lines = [
        "/* Generated by aeroctl.rigcodegen from the rig model file and the policy table; do not edit.",
        f" * model {Path(path).name}, rig-model hash {sha}, policy {Path(policy).name} */",
        "#ifndef AEROCTL_RIG_CONFIG_H",
        "#define AEROCTL_RIG_CONFIG_H",
        "",
        '#include "app.h"',
        "",
        f'#define AEROCTL_RIG_MODEL_SHA256 "{sha}"',
        "",
        "static const app_rig_t app_rig_config = {",
        f"    .model_name = {_c_string(name)},",
        f"    .model_sha256 = {{{hash_init}}},",
    ]
    lines += [f"    .{f} = {_c_float(vals[f])}," for f, _, _ in FIELDS]
    lines += [f"    .{f} = {_c_float(pol[f])}, /* {u} */" for f, u in POLICY_UNITS.items()]
    lines += ["};", "", "#endif", ""]
    return "\n".join(lines)


def render_text(path: str | Path, policy: str | Path = POLICY_FILE) -> str:
    """The text of ``rig_config.txt``: the same parameters as ``key = value`` lines, for the host
    runner (``--rig``).

    Parameters
    ----------
    path : str or Path
        The rig model file.
    policy : str or Path
        The policy table.

    Returns
    -------
    str
        The file's text: model name and hash, then every field, ``%.9g``.
    """
    name, vals, sha = read_rig(path)
    pol = read_policy(policy)
    lines = [
        f"# aeroctl rig parameters from {Path(path).name} and {Path(policy).name}",
        f"model_name = {name}",
        f"model_sha256 = {sha}",
    ]
    lines += [f"{f} = {vals[f]:.9g}" for f, _, _ in FIELDS]
    lines += [f"{f} = {pol[f]:.9g}" for f in POLICY_UNITS]
    return "\n".join(lines) + "\n"


def _write(path: Path, text: str) -> None:
    tmp = path.with_suffix(path.suffix + ".tmp")
    tmp.write_text(text)
    tmp.replace(path)


def write_rig_files(model: str | Path, out_dir: str | Path, policy: str | Path = POLICY_FILE) -> tuple[Path, Path]:
    """Write rig_config.h and rig_config.txt into out_dir.

    Parameters
    ----------
    model : str or Path
        The rig model file.
    out_dir : str or Path
        Folder for the two files (created; each file is replaced atomically).
    policy : str or Path
        The policy table.

    Returns
    -------
    (Path, Path)
        The header's and the text file's paths.
    """
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    h, t = out / "rig_config.h", out / "rig_config.txt"
    _write(h, render_header(model, policy))
    _write(t, render_text(model, policy))
    return h, t


def main(argv: list[str] | None = None) -> int:
    """``python -m aeroctl.rigcodegen MODEL.toml OUT_DIR [POLICY.toml]`` (the firmware build calls it).

    Parameters
    ----------
    argv : list of str or None
        ``MODEL.toml OUT_DIR [POLICY.toml]``, as on the command line (the default).

    Returns
    -------
    int
        Exit code: 0 written, 1 a bad model or policy file (one line on stderr), 2 usage.
    """
    from .cliutil import tool_main

    return tool_main(
        argv,
        "python -m aeroctl.rigcodegen MODEL.toml OUT_DIR [POLICY.toml]",
        (2, 3),
        write_rig_files,
        "rigcodegen",
        error_exit=1,
    )


if __name__ == "__main__":
    sys.exit(main())
