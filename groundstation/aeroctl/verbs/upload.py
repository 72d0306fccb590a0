"""``aeroctl upload``: upload a gain-set file to the firmware (signed)

Validate FILE with the gain-set loader (a file whose content hash does not match never leaves
the ground station), stage each schedule entry, commit, and wait for the acknowledgement that
echoes the set's hash as active. A set designed for another rig model than the firmware reports
(status_t.rig_model_hash) is refused before anything is sent (exit 2). Exit 3 with the
firmware's reason on a refusal (armed, invalid, ...), 4 without an answer (link down or wrong
key), 5 if the commit's ack or the status after it names another gain set as active.
"""

from __future__ import annotations

from ..ops.common import link_verb


def register(sub) -> None:
    with link_verb(sub, __doc__, run) as p:
        p.add_argument("--gains", metavar="FILE", required=True, help="gain-set file (gains/sets/*.toml)")


def run(args) -> int:
    from ..gainset import load_gainset
    from ..ops.common import open_client
    from ..ops.upload import upload_gainset

    gs = load_gainset(args.gains)
    client = open_client(args)
    try:
        ack = upload_gainset(client, gs)
    finally:
        client.close()
    if args.json:
        from ..ops.common import ack_dict
        from ..cliutil import print_json

        print_json(ack_dict("upload", ack, gain_set_name=gs.name, entries=len(gs.entries)))
        return 0
    print(f"active gain set {gs.name} {bytes(ack.active_gain_hash).hex()}")
    return 0
