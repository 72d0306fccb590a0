"""Options shared by the verbs that talk to the firmware, and opening their client."""

from __future__ import annotations

import os
from contextlib import contextmanager

from ..cliutil import add_json_arg, number_type, print_json
from ..errors import UserError
from ..link import KEY_ENV, Signer, load_key
from .bus import add_lcm_arg
from .client import DEFAULT_BAUD, Client, LcmEndpoint, PortEndpoint


# argparse types of the link options (a bad $AEROCTL_TIMEOUT_S is reported like a bad --timeout)
timeout_seconds = number_type(float, 0, 3600, lo_open=True, unit="s", hint=" (also check $AEROCTL_TIMEOUT_S)")
retry_count = number_type(int, 0, 100)
baud_rate = number_type(int, 1200, 12_000_000, unit="Bd")


def add_key_arg(parser, required_text: str = "needed to sign") -> None:
    """``--key-file FILE``: the rig key (default ``$AEROCTL_KEY_FILE``).

    Parameters
    ----------
    parser : argparse.ArgumentParser
        The verb's parser.
    required_text : str
        What ``--help`` says the key is for.
    """
    parser.add_argument(
        "--key-file", metavar="FILE", default=None, help=f"rig key file ({required_text}; default: ${KEY_ENV})"
    )


def add_link_args(parser, signs: bool = True) -> None:
    """``--port DEV`` (direct) or ``--lcm-url`` (through the bridge), key, timeout, retries,
    baud and ``--json``: the options of every verb that talks to the firmware.

    Parameters
    ----------
    parser : argparse.ArgumentParser
        The verb's parser.
    signs : bool
        The verb sends signed commands (so the key is needed), rather than only reading status.
    """
    parser.add_argument(
        "--port",
        metavar="DEV",
        default=None,
        help="talk to the firmware directly on this serial device, pty or "
        "socket:// URL instead of through 'aeroctl bridge' on LCM",
    )
    add_lcm_arg(parser)
    add_key_arg(
        parser,
        "needed to sign" if signs else "optional: without it the periodic status is shown instead of requesting one",
    )
    # the default stays text so a bad $AEROCTL_TIMEOUT_S is a one-line usage error of the verb
    # that uses it (argparse converts string defaults with `type`), not a traceback of all
    parser.add_argument(
        "--timeout",
        type=timeout_seconds,
        default=os.environ.get("AEROCTL_TIMEOUT_S", "1"),
        metavar="S",
        help="seconds to wait for each acknowledgement (default $AEROCTL_TIMEOUT_S, else 1)",
    )
    parser.add_argument(
        "--retries", type=retry_count, default=3, metavar="N", help="send again this many times on timeout (default 3)"
    )
    parser.add_argument(
        "--baud",
        type=baud_rate,
        default=DEFAULT_BAUD,
        help=f"with --port on a real UART: its baud rate (default {DEFAULT_BAUD}, the board's)",
    )
    add_json_arg(parser)


def signer_from_args(args, required: bool = True) -> Signer | None:
    """The signer of the rig key the verb's options name.

    Parameters
    ----------
    args : argparse.Namespace
        The verb's arguments (``--key-file``).
    required : bool
        Fail without a key (``False``: None when no key is given at all).

    Returns
    -------
    Signer or None
        The key with a fresh counter.
    """
    if args.key_file is None and not os.environ.get(KEY_ENV) and not required:
        return None
    return Signer(load_key(args.key_file))


def open_client(args, required_key: bool = True) -> Client:
    """A :class:`Client` on the link the verb's options name: the serial device of ``--port``,
    else the bridge on LCM.

    Parameters
    ----------
    args : argparse.Namespace
        The verb's arguments (:func:`add_link_args`).
    required_key : bool
        The verb signs, so a key must be given.

    Returns
    -------
    Client
        The client; close it when done.
    """
    signer = signer_from_args(args, required_key)
    if args.port and args.lcm_url:
        raise UserError("give either --port or --lcm-url, not both")
    ep = PortEndpoint(args.port, signer, baudrate=args.baud) if args.port else LcmEndpoint(args.lcm_url)
    return Client(ep, signer, timeout_s=args.timeout, retries=args.retries)


def command_t():
    """The LCM ``command_t`` class (its ``OP_*`` constants name the ops).

    Returns
    -------
    type
        ``aeroctl_msgs.command_t``.
    """
    from ..link import new_message

    return type(new_message("command_t"))


def ack_dict(what: str, ack, **extra) -> dict:
    """An OK ack as JSON-able values, every code by its name.

    Parameters
    ----------
    what : str
        The request, e.g. ``"arm"``.
    ack : ack_t
        The firmware's acknowledgement.
    **extra
        More keys for the JSON (e.g. ``airspeed_m_s``).

    Returns
    -------
    dict
        Request, tick, state, active entry, active gain-set hash, flags and conditions.
    """
    from .names import error_bit_names, state_name

    flags, conds = error_bit_names(ack.error_bits)
    d = {
        "request": what,
        "ok": True,
        "tick": ack.tick,
        "state": state_name(ack.safety_state),
        "entry": ack.active_entry_index,
        "active_gain_hash": bytes(ack.active_gain_hash).hex(),
        "flags": flags,
        "conditions": conds,
    }
    d.update(extra)
    return d


def report_ack(args, what: str, ack, note: str = "", **extra) -> None:
    """Print an OK ack: one line, or the JSON of :func:`ack_dict` with --json.

    Parameters
    ----------
    args : argparse.Namespace
        The verb's arguments (``--json``).
    what : str
        The request, e.g. ``"arm"``.
    ack : ack_t
        The firmware's acknowledgement.
    note : str
        Added to the end of the text line.
    **extra
        More keys for the JSON.
    """
    from .names import state_name

    if getattr(args, "json", False):
        print_json(ack_dict(what, ack, **extra))
        return
    print(
        f"{what}: ok; state {state_name(ack.safety_state)}, entry "
        f"{ack.active_entry_index}, gains {bytes(ack.active_gain_hash).hex()[:16]}{note}"
    )


def run_command(args, op_name: str, what: str, report: bool = True, **fields):
    """Send one command, wait for its ack, report it (:func:`report_ack`).

    Parameters
    ----------
    args : argparse.Namespace
        The verb's arguments (:func:`add_link_args`).
    op_name : str
        The ``command_t`` op constant, e.g. ``"OP_RESET"``.
    what : str
        The request's name in messages and the report.
    report : bool
        Print the ack (``False``: the caller reports it).
    **fields
        Other ``command_t`` fields, e.g. ``airspeed_m_s``.

    Returns
    -------
    ack_t
        The OK ack; a refusal is raised as :class:`Refused` (exit 3), no answer as
        :class:`NoAnswer` (exit 4).
    """
    client = open_client(args)
    try:
        ack = client.check(client.command(getattr(command_t(), op_name), what, **fields), what)
    finally:
        client.close()
    if report:
        report_ack(args, what, ack)
    return ack


@contextmanager
def link_verb(sub, doc: str, run, signs: bool = True, **fields):
    """Register a verb that talks to the firmware: ``with link_verb(...) as p:`` gives its
    parser (texts from the verb module's docstring, :func:`aeroctl.cliutil.add_verb`) to add
    the verb's own options to; the link options (:func:`add_link_args`) follow them, and
    ``run`` is set as the verb's function.

    Parameters
    ----------
    sub : argparse._SubParsersAction
        The ``aeroctl`` sub-parsers.
    doc : str
        The verb module's ``__doc__``.
    run : callable(argparse.Namespace) -> int
        What the verb does.
    signs : bool
        The verb sends signed commands (see :func:`add_link_args`).
    **fields
        Values for ``{name}`` fields of the description.

    Yields
    ------
    argparse.ArgumentParser
        The verb's parser.
    """
    from ..cliutil import add_verb

    p = add_verb(sub, doc, **fields)
    yield p
    add_link_args(p, signs)
    p.set_defaults(func=run)


def add_command_verb(sub, doc: str, op_name: str) -> None:
    """Register a verb that sends one signed command without fields and reports its ack
    (``aeroctl disarm``, ``reset``, ``save``).

    Parameters
    ----------
    sub : argparse._SubParsersAction
        The ``aeroctl`` sub-parsers (what a verb module's ``register`` gets).
    doc : str
        The verb module's ``__doc__`` (:func:`aeroctl.cliutil.add_verb`); the verb's name is
        also the request's name in the report.
    op_name : str
        The ``command_t`` op constant to send, e.g. ``"OP_RESET"``.
    """
    verb = doc.split("``")[1].split()[1]

    def run(args) -> int:
        run_command(args, op_name, verb)
        return 0

    with link_verb(sub, doc, run):
        pass
