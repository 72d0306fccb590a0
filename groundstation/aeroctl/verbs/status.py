"""``aeroctl status``: the firmware's heartbeat (state, gains, versions, error counters)."""

from __future__ import annotations

from ..cliutil import add_json_arg, print_json
from ..ops.common import add_link_args


def register(sub) -> None:
    p = sub.add_parser("status", help="show the firmware status (state, gains, versions, counters)",
                       description="Request a status_t (signed, when a key is available; else "
                       "wait for the periodic one) and show it with the error counters of the "
                       "latest telemetry frame.")
    add_link_args(p, signs=False)
    add_json_arg(p)
    p.set_defaults(func=run)


def run(args) -> int:
    from ..ops.client import status_dict
    from ..ops.common import open_client

    client = open_client(args, required_key=False)
    try:
        st, tlm = client.wait_status(max(args.timeout, 1.0) * (args.retries + 1))
    finally:
        client.close()
    d = status_dict(st, tlm)
    if args.json:
        print_json(d)
        return 0
    print(f"state        {d['state']}" + (f" (trip reason {d['trip_reason']})" if d["trip_reason"] else ""))
    print(f"gains        {d['gain_set_name'] or '-'} {d['gain_set_hash']}")
    print(f"entry        {d['gain_entry_index']} of {d['gain_entry_count']}")
    print(f"rig model    {d['rig_model_hash']}")
    print(f"firmware     {d['fw_version']} protocol {d['protocol_version']}, "
          f"tick {d['tick']} at {d['tick_rate_hz']:g} Hz, up {d['uptime_s']:.1f} s")
    print(f"error bits   0x{d['error_bits']:08x}")
    c = d.get("counters")
    if c:
        print("counters     " + ", ".join(f"{k} {v}" for k, v in c.items()))
    return 0
