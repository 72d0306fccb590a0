"""``aeroctl status``: show the firmware status (state, gains, versions, counters)

Request a status_t (signed, when a key is available; else wait for the periodic one) and show it
with the error counters of the latest telemetry frame. With the key only a status carrying the
firmware's tag and sent after the request is shown (forged or replayed ones are ignored and
counted); without it the status cannot be verified and is shown marked unverified.
"""

from __future__ import annotations

from ..cliutil import print_json
from ..ops.common import link_verb


def register(sub) -> None:
    with link_verb(sub, __doc__, run, signs=False):
        pass


def run(args) -> int:
    from ..ops.client import status_dict
    from ..ops.common import open_client

    import sys

    client = open_client(args, required_key=False)
    try:
        st, tlm = client.wait_status(max(args.timeout, 1.0) * (args.retries + 1))
    finally:
        client.close()
    d = status_dict(st, tlm)
    d["verified"] = client.verified
    d["ignored"] = dict(client.forged)
    if not client.verified:
        sys.stderr.write(
            "status: unverified: without the rig key (--key-file or $AEROCTL_KEY_FILE) "
            "the firmware's tag cannot be checked, and any process on the bus could have "
            "sent this status\n"
        )
    if args.json:
        print_json(d)
        return 0
    print_status(d)
    return 0


def print_status(d: dict) -> None:
    """The status as a person reads it: names, never codes.

    Parameters
    ----------
    d : dict
        The status as :func:`aeroctl.ops.client.status_dict` gives it.
    """
    import math

    trip = d["trip_reason"]
    print(f"state          {d['state']}" + (f" (trip: {trip})" if trip != "none" else ""))
    print(f"trip reason    {trip}")
    rel = d["arm_on_release"]
    if rel != "none":
        why = f" ({d['release_refusal'].replace('_', ' ')})" if d.get("release_refusal") else ""
        print(f"arm on release {rel.replace('_', ' ')}{why}")
    print(f"conditions     {', '.join(d['conditions']) or 'none'}")
    print(f"flags          {', '.join(d['flags']) or 'none'}")
    m = d.get("measured")
    if m:
        print(f"measured       plunge {m['h_m'] * 1e3:.2f} mm, pitch {math.degrees(m['alpha_rad']):.2f}°")
    print(f"gains          {d['gain_set_name'] or '-'} {d['gain_set_hash']}")
    print(f"entry          {d['gain_entry_index']} of {d['gain_entry_count']}")
    print(f"rig model      {d['rig_model_hash']}")
    t = d["tick"] / d["tick_rate_hz"] if d["tick_rate_hz"] else float("nan")
    print(f"time           t = {t:.2f} s (tick {d['tick']} at {d['tick_rate_hz']:g} Hz), up {d['uptime_s']:.1f} s")
    print(f"firmware       {d['fw_version']} protocol {d['protocol_version']}")
    print(
        f"verified       {'yes (the firmware tag, sent after the request)' if d.get('verified') else 'NO (no rig key)'}"
    )
    c = d.get("counters")
    if c:
        print("counters       " + ", ".join(f"{k} {v}" for k, v in c.items()))
