"""Names of the firmware's wire codes, from the LCM types' constants (protocol/*.lcm), and the
operator's text for a refusal.

Every code the firmware reports (safety state, trip reason, error bit, arm-on-release state,
refusal) is a named constant of an LCM type, checked against the firmware's enums by
``static_assert`` in ``firmware/core/link.c``; the names here are those constants, lower-cased
without their prefix, so the ground station never shows a raw number.
"""

from __future__ import annotations

import math
from functools import lru_cache

from ..link import wire_const, wire_names


@lru_cache(maxsize=None)
def consts(type_name: str, prefix: str) -> dict[int, str]:
    """``{value: name}`` of the constants ``PREFIX*`` of an LCM type (aeroctl.link.wire_names)."""
    return wire_names(type_name, prefix)


def _name(table: dict[int, str], code: int, what: str) -> str:
    return table.get(code, f"unknown {what} {code}")


def _namer(type_name: str, prefix: str, what: str, field: str, example: str):
    """One of the code -> name functions below: the ``prefix*`` constants of ``type_name``."""

    def name(code: int) -> str:
        return _name(consts(type_name, prefix), code, what)

    name.__doc__ = f"""The {what}'s name (``{type_name}.{prefix}*``, e.g. ``"{example}"``).

    Parameters
    ----------
    code : int
        ``{field}`` as the firmware reports it.

    Returns
    -------
    str
        Its name, or ``"unknown {what} N"``.
    """
    return name


state_name = _namer("status_t", "STATE_", "state", "status_t.safety_state", "armed")
trip_name = _namer("status_t", "TRIP_", "trip reason", "status_t.trip_reason", "stall")
release_name = _namer("status_t", "RELEASE_", "arm-on-release state", "status_t.arm_on_release", "waiting")
refusal_name = _namer("ack_t", "REFUSE_", "refusal", "ack_t.refusal", "limit_exceeded")
for _f, _n in (
    (state_name, "state_name"),
    (trip_name, "trip_name"),
    (release_name, "release_name"),
    (refusal_name, "refusal_name"),
):
    _f.__name__ = _f.__qualname__ = _n


def error_bit_names(bits: int) -> tuple[list[str], list[str]]:
    """``error_bits`` as (flags, conditions), each by name.

    Parameters
    ----------
    bits : int
        ``error_bits`` of a status, telemetry frame or ack.

    Returns
    -------
    flags : list of str
        The app status flags set (e.g. ``tx_dropped``); a bit with no name is ``bit N``.
    conditions : list of str
        The safety conditions present, by trip reason name (e.g. ``stall``).
    """
    bits &= 0xFFFFFFFF
    first = wire_const("status_t", "ERRBIT_COND_FIRST")
    n_trips = wire_const("status_t", "TRIP_COUNT")
    flag_names = {b: n for b, n in consts("status_t", "ERRBIT_").items() if n != "cond_first"}
    trips = consts("status_t", "TRIP_")
    flags, conds = [], []
    for b in range(32):
        if not bits & (1 << b):
            continue
        if first <= b < first + n_trips:
            conds.append(trips.get(b - first, f"bit {b}"))
        else:
            flags.append(flag_names.get(b, f"bit {b}"))
    return flags, conds


def _deg(rad: float) -> str:
    return f"{math.degrees(rad):.1f}°"


def condition_text(cond: str, h_m: float, alpha_rad: float, limit: float) -> str:
    """One present condition with the measured value against its threshold.

    Parameters
    ----------
    cond : str
        The condition (a trip reason name, :func:`error_bit_names`).
    h_m, alpha_rad : float
        Measured plunge [m] and pitch [rad].
    limit : float
        The condition's threshold (rad for stall and pitch, m for plunge; 0: not known).

    Returns
    -------
    str
        E.g. ``"stall condition present: pitch 14.1° > 13°"``; without a threshold only the
        condition's name.
    """
    if cond == "stall" and limit:
        op = "<" if limit < 0 else ">"
        return f"stall condition present: pitch {_deg(alpha_rad)} {op} {math.degrees(limit):g}°"
    if cond == "plunge_travel" and limit:
        return f"plunge travel condition present: plunge {h_m * 1e3:.1f} mm beyond ±{limit * 1e3:g} mm"
    if cond == "pitch_travel" and limit:
        return f"pitch travel condition present: pitch {_deg(alpha_rad)} beyond ±{math.degrees(limit):g}°"
    return f"{cond.replace('_', ' ')} condition present"


_REFUSAL_TEXT = {
    "enc_unhealthy": "encoders unhealthy (a count jump in the last 0.1 s)",
    "no_gains": "no gain set loaded (aeroctl upload)",
    "airspeed_uncovered": "the commanded airspeed is outside every entry of the active gain set (aeroctl airspeed U)",
    "servo_not_neutral": "the flap has not returned to neutral yet",
    "in_fault": "the firmware is in fault: clear it with 'aeroctl reset' once its condition is gone "
    "(aeroctl status names the trip)",
}


def refusal_cause(ack) -> str | None:
    """The real cause of a refused arm, arm on release or reset.

    Parameters
    ----------
    ack : ack_t
        The refusal (``ack_t.refusal`` with the conditions and values it carries).

    Returns
    -------
    str or None
        The cause in words (the conditions with their values for ``limit_exceeded``), or None
        when the ack names none.
    """
    r = refusal_name(ack.refusal) if getattr(ack, "refusal", 0) else None
    if r is None:
        return None
    if r == "limit_exceeded":
        _, conds = error_bit_names(ack.error_bits)
        limits = [c for c in conds if c in ("stall", "plunge_travel", "pitch_travel")]
        if limits:
            # limit_value is the threshold of the first one (firmware: stall, plunge, pitch)
            first = condition_text(limits[0], ack.y_plunge_m, ack.y_pitch_rad, ack.limit_value)
            rest = [condition_text(c, 0.0, 0.0, 0.0) for c in limits[1:]]
            return "; ".join([first] + rest)
        return "a stall or travel condition is present"
    return _REFUSAL_TEXT.get(r, r.replace("_", " "))
