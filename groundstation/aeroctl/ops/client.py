"""Signed requests to the firmware that wait for their ``ack_t``, either through the bridge
(LCM) or directly on a serial port.

A request is signed here (the tools hold the rig key, the bridge need not): on LCM the up
channels carry ``lcm | counter | tag`` (:func:`aeroctl.link.signed_body`); on a port the
client frames it itself. Each request gets one ack echoing ``seq``, the request channel and
``op``; without one within ``timeout_s`` it is sent again (new counter, same seq) up to
``retries`` times. The firmware answers such a retry of the request it last executed on that
channel with the ack it remembered, without executing it again (firmware/core/link.h,
"Retries"), so a late ack never turns an executed COMMIT or ARM into a NACK. Acks whose seq,
channel or op is not the request's (late answers to earlier tries or requests) are ignored. A
request answered NACK_NO_TIME (the firmware just booted and no heartbeat echoing its boot id
has given it its time yet: firmware/core/link.h) was not executed: it is signed again every
0.2 s for up to 5 s before the refusal is reported.

Downlink authentication (protocol/framing.md): any process on the bus can publish on
AEROCTL_ACK and AEROCTL_STATUS, so an ack counts only when its tag is the firmware's
(SipHash-2-4 under the downlink key derived from the rig key) and its ``request_counter`` is
the signing counter of one of this request's tries (or names none and refuses: the firmware's
answer to a request it refused before authenticating it); a status only with a valid tag and an
``rx_counter`` at least the counter of this client's status request (or of its last
acknowledged request, for the periodic one): an old genuine one replayed is refused too. Every
other ack or status is ignored and counted (:attr:`Client.forged`), and the first one is named
in one line. Without a key nothing can be verified: only ``aeroctl status`` runs then, and
says that what it shows is unverified.

Exit statuses of the errors raised here: 3 refused (:class:`Refused`), 4 no answer
(:class:`NoAnswer`), 5 acknowledged but the firmware names another gain set than the one
meant (:class:`WrongGainSet`).
"""

from __future__ import annotations

import secrets
import sys
import time
from collections import deque

from ..errors import UserError
from ..link import (
    FrameDecoder,
    Signer,
    body_counter,
    down_key,
    frame_from_body,
    load_channels,
    new_message,
    signed_body,
    tag_ok,
    unpack_name,
    wire_names,
)
from ..link.auth import counter_time
from ..link.downauth import verified_boot_id

ACK, STATUS, TELEMETRY = "AEROCTL_ACK", "AEROCTL_STATUS", "AEROCTL_TELEMETRY"
COMMAND, GAIN_ENTRY, HEARTBEAT = "AEROCTL_COMMAND", "AEROCTL_GAIN_ENTRY", "AEROCTL_GS_HEARTBEAT"
STATE_NAMES = wire_names("status_t", "STATE_")  # {0: "disarmed", 1: "armed", 2: "fault"}
HEARTBEAT_PERIOD_S = 0.2
NACK_NO_TIME = {v: k for k, v in wire_names("ack_t", "NACK_").items()}["no_time"]
NO_TIME_RESENDS = 25  # a request refused as "no time yet" is signed again, up to this often ...
NO_TIME_WAIT_S = 0.2  # ... this far apart (5 s: the bridge sees a status and echoes it in < 1 s)
# The board's default link rate (firmware/board/board.h BOARD_CONFIG_DEFAULT.link_baud; the
# default telemetry needs ~146 kBd, tests/firmware/board/test_link_budget.py).
DEFAULT_BAUD = 2_000_000  # the board's default link rate (firmware/board/board.h): 1 kHz telemetry fits


class Refused(UserError):
    """The firmware answered with a NACK (exit status 3)."""

    exit_code = 3


class NoAnswer(UserError):
    """No acknowledgement after every retry (exit status 4)."""

    exit_code = 4


class WrongRig(UserError):
    """A gain set designed for another rig model than the firmware runs (exit status 2: the
    input is wrong for this rig; nothing was sent that changes state)."""

    exit_code = 2


class WrongGainSet(UserError):
    """The firmware said OK but reports another active gain set than expected (exit status 5)."""

    exit_code = 5


def ack_reason(result: int) -> str:
    """``ack_t.result`` as text: ``ok``, ``bad_state``, ``invalid_gains``...

    Parameters
    ----------
    result : int
        ``ack_t.result`` (0 OK, else an ``ack_t.NACK_*`` code).

    Returns
    -------
    str
        The code's name, or ``"unknown result N"``.
    """
    names = wire_names("ack_t", "NACK_")
    names[0] = "ok"
    return names.get(result, f"unknown result {result}")


# What a refusal most likely means, for the operator.
_HINTS = {
    "bad_state": "not allowed in the firmware's current state (armed? fault?)",
    "invalid_gains": "the firmware's validation refused the gains (sizes, non-finite values, "
    "tick rate or an airspeed range it does not cover)",
    "digest_mismatch": "entry digest does not match its content (corrupted in transit?)",
    "out_of_range": "argument out of range",
    "unknown_op": "the firmware does not know this request",
    "hash_mismatch": "the active gain set is not the one given",
    "no_gains": "no valid gain set loaded",
    "flash_error": "gain storage failed",
    "incomplete_set": "schedule entries missing",
    "rig_mismatch": "the gain set was designed for another rig model than the firmware runs "
    "(its [meta] model_sha256 is not status_t.rig_model_hash)",
    "clock_ahead": "signed ahead of the rig's time",
    "no_time": "the firmware has no time yet this boot: it takes it from a heartbeat echoing "
    "its boot id (status_t.boot_id), normally the bridge's within a second of boot; is the "
    "bridge running with the rig key?",
}


def refusal_text(what: str, ack) -> str:
    """One line for a refused request: the real cause when the ack carries one, else the result's
    meaning.

    Parameters
    ----------
    what : str
        The request, e.g. ``"arm"``.
    ack : ack_t
        The refusal; a refused arm, arm on release or reset carries its cause (``stall
        condition present: pitch 14.1° > 13°``).

    Returns
    -------
    str
        The cause, the firmware's state and the active gain set's hash prefix.
    """
    from .names import refusal_cause, state_name

    r = ack_reason(ack.result)
    state = state_name(ack.safety_state)
    cause = refusal_cause(ack)
    if cause is None and r == "clock_ahead":
        from ..link.auth import SENDER_ENV, sender_from_env

        cause = (
            f"this PC's clock is {ack.limit_value:.1f} s ahead of the rig's time (the newest "
            f"signed frame it accepted, from the bridge's heartbeat or another tool, plus its "
            f"uptime since; this tool signs as sender {sender_from_env()}): set this PC's "
            f"clock right (NTP), or give a tool with a clock of its own an id of its own "
            f"({SENDER_ENV}); nothing was executed, the key is fine"
        )
    if cause is None:
        hint = _HINTS.get(r, "?")
        if r == "bad_state":
            hint = f"not allowed while {state}" + (" ('aeroctl reset' clears a fault)" if state == "fault" else "")
        cause = f"{r} ({hint})"
    return (
        f"{what} refused by the firmware: {cause}; state {state}, active gains {bytes(ack.active_gain_hash).hex()[:16]}"
    )


class LcmEndpoint:
    """Requests through ``aeroctl bridge`` on the LCM bus."""

    def __init__(self, url: str | None = None):
        from .bus import open_lcm

        self.table = load_channels()
        self.lc = open_lcm(url)
        self._in: deque = deque()
        self._subs = [self.lc.subscribe(name, self._on) for name in (ACK, STATUS, TELEMETRY)]
        self.via = "bridge (LCM)"

    def _on(self, channel: str, data: bytes) -> None:
        ch = self.table.by_name[channel]
        try:
            self._in.append((ch, ch.msg_class.decode(data), bytes(data[: ch.lcm_size])))
        except (ValueError, KeyError):
            pass  # not ours

    def send_body(self, channel_name: str, body: bytes) -> None:
        self.lc.publish(channel_name, body)

    def poll(self, timeout_s: float) -> list:
        """(channel, message, LCM bytes) of what arrived, waiting up to ``timeout_s`` for one."""
        end = time.monotonic() + timeout_s
        while not self._in:
            left = end - time.monotonic()
            if left <= 0:
                break
            self.lc.handle_timeout(max(1, int(left * 1000)))
        out = list(self._in)
        self._in.clear()
        return out

    def idle(self) -> None:
        pass

    def close(self) -> None:
        """Unsubscribe and let go of the bus (its sockets and thread; see
        :func:`aeroctl.ops.bus.close_lcm`)."""
        from .bus import close_lcm

        close_lcm(self.lc, self._subs)
        self._subs, self.lc = [], None


class PortEndpoint:
    """Requests straight on the firmware's serial port (no bridge). Sends the ground-station
    heartbeat itself while open, when it has a signer."""

    def __init__(self, port: str, signer: Signer | None = None, baudrate: int = DEFAULT_BAUD):
        import serial

        self.table = load_channels()
        try:
            self.ser = serial.serial_for_url(port, baudrate=baudrate, timeout=0.02, write_timeout=1.0)
        except (serial.SerialException, OSError, ValueError) as exc:
            raise UserError(f"cannot open port {port}: {exc}") from None
        self.port = port
        self.dec = FrameDecoder(rx_direction="down", table=self.table)
        self.signer = signer
        self._hb_seq = 0
        self._hb_next = 0.0
        self.via = f"port {port}"
        self._down_key = down_key(signer.key) if signer is not None else None
        self.boot_id = 0  # echoed in the heartbeats: the boot of the newest verified status

    def send_body(self, channel_name: str, body: bytes) -> None:
        import serial

        try:
            self.ser.write(frame_from_body(self.table.get(channel_name), body))
        except (serial.SerialException, OSError) as exc:
            raise UserError(f"port {self.port}: write failed: {exc}") from None

    def idle(self) -> None:
        now = time.monotonic()
        if self.signer is None or now < self._hb_next:
            return
        self._hb_next = now + HEARTBEAT_PERIOD_S
        ch = self.table.get(HEARTBEAT)
        msg = new_message("gs_heartbeat_t")
        msg.utime, msg.seq = time.time_ns() // 1000, self._hb_seq
        msg.boot_id = self.boot_id
        self._hb_seq = (self._hb_seq + 1) & 0x7FFFFFFF
        self.send_body(HEARTBEAT, signed_body(ch, msg.encode(), self.signer))

    def poll(self, timeout_s: float) -> list:
        import serial

        end = time.monotonic() + timeout_s
        out = []
        while True:
            self.idle()
            try:
                data = self.ser.read(max(1, self.ser.in_waiting))
            except (serial.SerialException, OSError) as exc:
                raise UserError(f"port {self.port}: read failed: {exc}") from None
            for r in self.dec.feed_bulk(data):
                out.append((r.channel, r.message, r.lcm_bytes))
                if r.channel.name == STATUS and self._down_key is not None:
                    b = verified_boot_id(self._down_key, r.channel.id, r.lcm_bytes, r.channel.msg_class)
                    if b is not None and b != self.boot_id:
                        self.boot_id = b
                        self._hb_next = 0.0  # echo it now: the firmware takes its time from it
            if out or time.monotonic() >= end:
                return out

    def close(self) -> None:
        self.ser.close()


class Client:
    """Signed requests with retries; ``endpoint`` is an :class:`LcmEndpoint` or :class:`PortEndpoint`."""

    def __init__(self, endpoint, signer: Signer | None, timeout_s: float = 1.0, retries: int = 3, log=None):
        if retries < 0 or not timeout_s > 0:
            raise UserError("--retries must be >= 0 and --timeout > 0")
        self.ep = endpoint
        self.signer = signer
        self.timeout_s = timeout_s
        self.retries = retries
        self.table = endpoint.table
        self._seq = secrets.randbelow(1 << 30)
        self.log = log or (lambda text: sys.stderr.write(text + "\n"))
        self.last_status = None
        self.last_telemetry = None
        self.down_key = down_key(signer.key) if signer is not None else None
        self.forged = {"ack": 0, "status": 0}  # ignored: no valid tag, or not an answer to us
        self._said_forged = False
        self.floor = 0  # signing time of the newest ack accepted: older statuses are stale
        self._backlog: list = []  # what arrived after an accepted ack in the same poll

    def _poll(self, timeout_s: float) -> list:
        if self._backlog:
            out, self._backlog = self._backlog, []
            return out
        return self.ep.poll(timeout_s)

    def next_seq(self) -> int:
        self._seq = (self._seq + 1) & 0x7FFFFFFF
        return self._seq

    def _forged(self, kind: str, why: str) -> None:
        self.forged[kind] += 1
        if not self._said_forged:
            self._said_forged = True
            self.log(
                f"ignoring a{'n' if kind == 'ack' else ''} {kind} that {why}: forged by a process "
                "on the bus, replayed, or from a firmware with another rig key; such messages "
                "are ignored and counted"
            )

    def _authentic(self, ch, raw: bytes) -> bool:
        """A tagged message (ack, status) whose tag is the firmware's; counted when not."""
        if self.down_key is None:
            return False
        if tag_ok(self.down_key, ch.id, raw):
            return True
        self._forged("ack" if ch.name == ACK else "status", "does not carry the firmware's tag")
        return False

    def _note(self, ch, msg, raw: bytes) -> None:
        """Keep the latest authentic status (unverified without a key) and telemetry frame."""
        if ch.name == STATUS:
            if self.down_key is None or self._authentic(ch, raw):
                self.last_status = msg
        elif ch.name == TELEMETRY:
            self.last_telemetry = msg

    def forged_text(self) -> str:
        n = self.forged["ack"] + self.forged["status"]
        return (
            (
                f"; {self.forged['ack']} ack(s) and {self.forged['status']} status message(s) without the "
                "firmware's tag or not answering this tool were ignored"
            )
            if n
            else ""
        )

    def request(self, channel_name: str, msg, what: str, op: int = 0):
        """Send ``msg`` (its ``seq`` is set here) signed, wait for its ack; return the ack.

        Raises :class:`NoAnswer` when every try timed out (with the firmware's auth-failure
        counter, when telemetry showed it rising: a wrong key or a replayed counter).
        """
        if self.signer is None:
            raise UserError(f"{what}: a rig key is needed (--key-file or AEROCTL_KEY_FILE)")
        ch = self.table.get(channel_name)
        msg.seq = self.next_seq()
        auth_before = self.last_telemetry.auth_failure_count if self.last_telemetry else None
        heard = 0  # frames from the firmware meanwhile (telemetry, status, other acks)
        counters: set[int] = set()  # the signing counters of this request's tries
        attempt, no_time_left = 0, NO_TIME_RESENDS
        while attempt <= self.retries:
            msg.utime = time.time_ns() // 1000
            body = signed_body(ch, msg.encode(), self.signer)
            counters.add(body_counter(ch, body))
            self.ep.send_body(ch.name, body)
            end = time.monotonic() + self.timeout_s
            resend = False
            while not resend and (left := end - time.monotonic()) > 0:
                batch = self._poll(min(left, 0.05))
                for i, (rch, rmsg, raw) in enumerate(batch):
                    self._note(rch, rmsg, raw)
                    heard += 1
                    if auth_before is None and rch.name == TELEMETRY:
                        auth_before = rmsg.auth_failure_count
                    if rch.name != ACK or not self._authentic(rch, raw):
                        continue
                    mine = rmsg.seq == msg.seq and rmsg.request_channel == ch.id and rmsg.request_op == op
                    bound = rmsg.request_counter & 0xFFFFFFFFFFFFFFFF in counters
                    # a refusal the firmware sent before authenticating the request (a gain
                    # entry cut unread while armed) names no counter: taken, never as success
                    unbound_refusal = rmsg.request_counter == 0 and rmsg.result != 0
                    if mine and bound and rmsg.result == NACK_NO_TIME and no_time_left > 0:
                        # just booted, its time not yet given by a heartbeat: not executed,
                        # not remembered; the same request signed again once it has one
                        no_time_left -= 1
                        self._backlog = batch[i + 1 :] + self._backlog
                        time.sleep(NO_TIME_WAIT_S)
                        resend = True
                        break
                    if mine and (bound or unbound_refusal):
                        self.floor = max(self.floor, counter_time(rmsg.request_counter & 0xFFFFFFFFFFFFFFFF))
                        self._backlog = batch[i + 1 :] + self._backlog
                        return rmsg
                    if mine:  # a genuine ack of another request, replayed as the answer to this one
                        self._forged("ack", "answers another request than the one it names")
            if resend:
                continue
            attempt += 1
            if attempt <= self.retries:
                self.log(f"{what}: no acknowledgement within {self.timeout_s:g} s, retry {attempt}/{self.retries}")
        hint = "link down, bridge not running, or firmware not listening"
        t = self.last_telemetry
        if t is not None and auth_before is not None and t.auth_failure_count > auth_before:
            hint = (
                f"the firmware refused the signature: auth failures {auth_before} -> "
                f"{t.auth_failure_count} (wrong rig key, or this sender's clock went back "
                "behind a request the rig already accepted from it?)"
            )
        elif heard:
            hint = (
                "the firmware is sending but did not acknowledge in time: it may have "
                "executed the request, check 'aeroctl status'"
            )
        raise NoAnswer(
            f"{what}: no acknowledgement after {self.retries + 1} tries via {self.ep.via} ({hint}){self.forged_text()}"
        )

    def command(self, op: int, what: str, **fields):
        """A ``command_t`` request; returns its ack (check ``result`` with :func:`check`)."""
        msg = new_message("command_t")
        msg.op = op
        for k, v in fields.items():
            setattr(msg, k, v)
        return self.request(COMMAND, msg, what, op=op)

    def check(self, ack, what: str):
        """The ack, or :class:`Refused` with the firmware's typed reason."""
        if ack.result != 0:
            raise Refused(refusal_text(what, ack))
        return ack

    def _fresh(self, status, floor: int) -> bool:
        """Sent after the firmware accepted a frame signed at ``floor`` [us] or later (a window
        per sender: the signing times compare, not the counters' sender bytes)."""
        return self.down_key is None or counter_time(status.rx_counter & 0xFFFFFFFFFFFFFFFF) >= floor

    def wait_status(self, timeout_s: float, request: bool = True, want_telemetry: bool = True):
        """The next authentic ``status_t`` (requested with OP_STATUS when signing is possible,
        else the periodic one) and, if one arrives meanwhile, the latest telemetry frame. With a
        key, a status counts only when its tag is valid and it was sent after this client's
        status request (its last acknowledged request, for the periodic one); without a key it
        is unverified (:attr:`verified` False)."""
        cls = type(new_message("command_t"))
        self.last_status = None
        self.last_telemetry = None
        floor = self.floor
        if request and self.signer is not None:
            ack = self.command(cls.OP_STATUS, "status")
            if ack.result == NACK_NO_TIME:
                # just booted and no heartbeat has given the firmware its time (no bridge, or
                # one with another key): it takes no request; its periodic status, tagged, is
                # all there is (not bound to a request of this tool)
                self.log(
                    "status: the firmware has no time yet this boot (no heartbeat echoing its "
                    "boot id: is the bridge running with the rig key?); showing its periodic status"
                )
            else:
                self.check(ack, "status")
                floor = counter_time(ack.request_counter & 0xFFFFFFFFFFFFFFFF)
        status = self.last_status if self.last_status is not None and self._fresh(self.last_status, floor) else None
        stale_seen = False
        end = time.monotonic() + timeout_s
        while (left := end - time.monotonic()) > 0:
            for rch, rmsg, raw in self._poll(min(left, 0.05)):
                self._note(rch, rmsg, raw)
                if rch.name == STATUS and status is None and self.last_status is rmsg:
                    if self._fresh(rmsg, floor):
                        status = rmsg
                    else:
                        stale_seen = True
            if status is not None and (self.last_telemetry is not None or not want_telemetry):
                break
        if status is None:
            why = " (only older ones, replayed?)" if stale_seen else ""
            raise NoAnswer(
                f"status: no {'authentic ' if self.verified else ''}status_t within {timeout_s:g} s via {self.ep.via}"
                f"{why}{self.forged_text()}"
            )
        return status, self.last_telemetry

    @property
    def verified(self) -> bool:
        """Whether acks and status are verified (the client holds the rig key)."""
        return self.down_key is not None

    def close(self) -> None:
        self.ep.close()


def status_dict(status, tlm=None) -> dict:
    """A status_t (and optionally a telemetry_t for the counters) as plain JSON-able values,
    every code by its name (:mod:`aeroctl.ops.names`).

    Parameters
    ----------
    status : status_t
        The firmware's status.
    tlm : telemetry_t or None
        The latest telemetry frame: adds the measured position and the link and tick counters.

    Returns
    -------
    dict
        State, trip reason, arm on release, conditions and flags, gain set (name, hash, entry),
        rig-model hash, tick and tick rate, uptime, versions; ``measured`` and ``counters``
        with ``tlm``.
    """
    from .names import error_bit_names, refusal_name, release_name, state_name, trip_name

    flags, conds = error_bit_names(status.error_bits)
    d = {
        "state": state_name(status.safety_state),
        "tick": status.tick,
        "uptime_s": status.uptime_us / 1e6,
        "fw_version": unpack_name(status.fw_version),
        "protocol_version": status.protocol_version,
        "gain_set_name": unpack_name(status.gain_set_name),
        "gain_set_hash": bytes(status.gain_set_hash).hex(),
        "gain_entry_index": status.gain_entry_index,
        "gain_entry_count": status.gain_entry_count,
        "tick_rate_hz": status.tick_rate_hz,
        "error_bits": status.error_bits & 0xFFFFFFFF,
        "flags": flags,
        "conditions": conds,
        "trip_reason": trip_name(status.trip_reason),
        "arm_on_release": release_name(getattr(status, "arm_on_release", 0)),
        "release_refusal": (refusal_name(status.release_refusal) if getattr(status, "release_refusal", 0) else None),
        "rig_model_hash": bytes(status.rig_model_hash).hex(),
    }
    if tlm is not None:
        d["measured"] = {"h_m": tlm.y_plunge_m, "alpha_rad": tlm.y_pitch_rad}
    if tlm is not None:
        d["counters"] = {
            "frames_dropped": tlm.frames_dropped_count,
            "crc_errors": tlm.crc_error_count,
            "tick_overruns": tlm.tick_overrun_count,
            "auth_failures": tlm.auth_failure_count,
        }
    return d
