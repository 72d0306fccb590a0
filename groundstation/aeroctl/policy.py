"""The policy table (``gains/policy.toml``): thresholds, timeouts and limits as data.

Each parameter has a value, a unit, a range and a line of documentation, as PX4 keeps its
parameters. The firmware gets the values through :mod:`aeroctl.rigcodegen` (rendered with the
rig model into ``app_rig_t``); the ground station's pre-checks read them here, so a limit the
tools check before sending is the limit the firmware enforces. Standard library only (the
firmware build runs it through rigcodegen).

>>> from aeroctl.policy import load_policy
>>> load_policy()["airspeed_max_m_s"]
60.0
"""

from __future__ import annotations

import math
import tomllib
from functools import lru_cache
from pathlib import Path

from .errors import UserError
from .fileio import read_text_file
from .paths import REPO_ROOT

POLICY_FILE = REPO_ROOT / "gains" / "policy.toml"
FORMAT = "aeroctl-policy-1"
# parameter -> unit; the order is app_rig_t's (firmware/core/app.h). Whole-number units are
# refused a fractional value.
UNITS = {
    "airspeed_max_m_s": "m/s",
    "plunge_margin_fraction": "1",
    "pitch_margin_deg": "deg",
    "overrun_limit_periods": "periods",
    "heartbeat_timeout_s": "s",
    "glitch_plunge_speed_m_s": "m/s",
    "glitch_pitch_rate_rad_s": "rad/s",
    "enc_healthy_after_s": "s",
    "innov_plunge_counts": "counts",
    "innov_pitch_counts": "counts",
    "innov_filter_s": "s",
    "innov_persist_s": "s",
    "excite_max_amplitude_deg": "deg",
    "gain_blend_s": "s",
    "telemetry_decimation_ticks": "ticks",
}
WHOLE_UNITS = ("periods", "ticks")


def _number(where: str, v) -> float:
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
        raise UserError(f"{where} must be a finite number, got {v!r}")
    return float(v)


def parse_policy(text: str, source: str = "<policy>") -> dict[str, float]:
    """``{parameter: value}`` from the text of a policy table.

    Every parameter of :data:`UNITS` must be there with its unit, a ``doc`` line, ``min`` and
    ``max`` (0 < min <= max) and a value within them (whole for counts and ticks).

    Parameters
    ----------
    text : str
        The table's TOML text (``gains/policy.toml``).
    source : str
        The file's name, for the errors.

    Returns
    -------
    dict of str to float
        Each parameter's value; a one-line :class:`UserError` naming the parameter on any
        mistake.
    """
    try:
        doc = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise UserError(f"policy {source}: not valid TOML: {exc}") from None
    if doc.get("format") != FORMAT:
        raise UserError(f"policy {source}: format must be {FORMAT!r}, got {doc.get('format')!r}")
    params = doc.get("param")
    if not isinstance(params, dict):
        raise UserError(f"policy {source}: no [param.*] tables")
    unknown = sorted(set(params) - set(UNITS))
    if unknown:
        raise UserError(f"policy {source}: unknown parameter {unknown[0]!r}")
    out = {}
    for name, unit in UNITS.items():
        where = f"policy {source}: [param.{name}]"
        p = params.get(name)
        if not isinstance(p, dict):
            raise UserError(f"{where} missing")
        extra = sorted(set(p) - {"value", "unit", "min", "max", "doc"})
        if extra:
            raise UserError(f"{where}: unknown key {extra[0]!r}")
        if p.get("unit") != unit:
            raise UserError(f"{where}: unit must be {unit!r}, got {p.get('unit')!r}")
        if not isinstance(p.get("doc"), str) or not p["doc"].strip():
            raise UserError(f"{where}: doc must say what the parameter does")
        v, lo, hi = (_number(f"{where} {k}", p.get(k)) for k in ("value", "min", "max"))
        if not 0 < lo <= hi:
            raise UserError(f"{where}: need 0 < min <= max, got [{lo}, {hi}]")
        if not lo <= v <= hi:
            raise UserError(f"{where}: value {v} is outside [{lo}, {hi}] {unit}")
        if unit in WHOLE_UNITS and v != int(v):
            raise UserError(f"{where}: value must be a whole number of {unit}, got {v}")
        out[name] = v
    return out


def read_policy(path: str | Path = POLICY_FILE) -> dict[str, float]:
    """Read and check a policy table file (:func:`parse_policy`).

    Parameters
    ----------
    path : str or Path
        The table (default ``gains/policy.toml``, the one the firmware is rendered from).

    Returns
    -------
    dict of str to float
        Each parameter's value.
    """
    return parse_policy(read_text_file(path, "policy"), str(Path(path)))


@lru_cache(maxsize=1)
def load_policy() -> dict[str, float]:
    """The repository's policy table (``gains/policy.toml``), read once."""
    return read_policy(POLICY_FILE)
