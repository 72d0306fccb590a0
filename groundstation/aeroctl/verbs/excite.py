"""``aeroctl excite``: start or stop a flap excitation (step, chirp, sine) while armed."""

from __future__ import annotations

import math

from ..cliutil import finite_float
from ..errors import UserError
from ..ops.common import add_link_args


def register(sub) -> None:
    p = sub.add_parser("excite", help="start/stop a flap excitation (signed; armed only)",
                       description="Add a flap excitation to the feedback: a step, a linear "
                       "chirp f0 -> f1, or a sine at f0, for a duration. --stop ends it.")
    p.add_argument("kind", choices=("step", "chirp", "sine", "stop"))
    p.add_argument("--amplitude-deg", type=finite_float, default=1.0, help="flap amplitude [deg] (1)")
    p.add_argument("--f0", type=finite_float, default=1.0, metavar="HZ", help="start frequency [Hz] (1)")
    p.add_argument("--f1", type=finite_float, default=10.0, metavar="HZ", help="chirp end frequency [Hz] (10)")
    p.add_argument("--duration", type=finite_float, default=5.0, metavar="S", help="duration [s] (5)")
    add_link_args(p)
    p.set_defaults(func=run)


def run(args) -> int:
    from ..ops.common import command_t, run_command

    if args.kind == "stop":
        run_command(args, "OP_EXCITE_STOP", "excitation stop")
        return 0
    if args.duration <= 0 or args.f0 < 0 or args.f1 < 0:
        raise UserError("--duration must be > 0 and frequencies >= 0")
    kind = getattr(command_t(), f"EXCITE_{args.kind.upper()}")
    run_command(args, "OP_EXCITE_START", f"excitation {args.kind}", excite_kind=kind,
                excite_amplitude_rad=math.radians(args.amplitude_deg), excite_f0_hz=args.f0,
                excite_f1_hz=args.f1, excite_duration_s=args.duration)
    return 0
