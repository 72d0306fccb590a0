"""``aeroctl rehash``: bring gain sets' recorded rig-model hash to the canonical form."""

from __future__ import annotations


def register(sub) -> None:
    p = sub.add_parser(
        "rehash",
        help="rewrite gain sets' [meta] model_sha256 as the canonical rig-model hash "
        "once their model's values are shown unchanged",
        description="A gain set records the hash of the rig model it was designed with. The hash "
        "is that of the model's values (comments and layout do not count); sets written when it "
        "was the hash of the file's bytes are rewritten here, but only when the model file (or "
        "--was, the file as it was) hashes to the recorded value and its values are the model "
        "file's values now. A set whose model values changed is refused: design it again.",
    )
    p.add_argument("--gains", metavar="FILE", nargs="+", required=True, help="gain-set files")
    p.add_argument(
        "--was",
        metavar="MODEL",
        help="the model file as the sets were designed with it "
        "(e.g. from git show REV:gains/models/nata-1997.toml), when it has changed since",
    )
    p.add_argument("--check", action="store_true", help="only check; exit 1 if a set would change")
    p.set_defaults(func=run)


def run(args) -> int:
    from ..rehash import rehash_gainset

    stale = 0
    for f in args.gains:
        old, new = rehash_gainset(f, args.was, dry_run=args.check)
        if old == new:
            print(f"{f}: model_sha256 {new[:16]} is current")
        else:
            stale += 1
            verb = "would become" if args.check else "->"
            print(f"{f}: model_sha256 {old[:16]} {verb} {new[:16]} (model values unchanged)")
    return 1 if args.check and stale else 0
