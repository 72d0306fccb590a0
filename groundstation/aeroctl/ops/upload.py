"""Gain upload: a validated gain-set file -> signed gain_entry_t per schedule entry -> commit,
checked against the hash the firmware then reports active."""

from __future__ import annotations

from ..gainset import GainSet, entry_f32_arrays
from ..link import gain_entry_digest, new_message, pack_name
from .client import GAIN_ENTRY, Client, Refused, WrongGainSet, WrongRig, refusal_text


def gain_entry_messages(gs: GainSet) -> list:
    """One ``gain_entry_t`` per schedule entry, digest set (seq/utime are set when sent).

    Parameters
    ----------
    gs : GainSet
        The validated gain set to send.

    Returns
    -------
    list of gain_entry_t
        The entries in schedule order, with the set's hash and name, the float matrices and
        the fractional bits the firmware quantises them with.
    """
    msgs = []
    for i, e in enumerate(gs.entries):
        m = new_message("gain_entry_t")
        m.set_hash = gs.set_hash()
        m.set_name = pack_name(gs.name)
        m.entry_index, m.entry_count, m.n_states = i, len(gs.entries), e.n_states
        m.airspeed_lo_m_s, m.airspeed_hi_m_s = e.airspeed_lo_mps, e.airspeed_hi_mps
        m.design_airspeed_m_s, m.tick_rate_hz = e.design_airspeed_mps, e.tick_hz
        for k in ("phi", "gamma", "l", "c", "k", "x", "y", "u"):
            setattr(m, f"{k}_frac_bits", int(e.q[k]))
        for k, v in entry_f32_arrays(e).items():
            setattr(m, k, v)
        m.digest = gain_entry_digest(m)
        msgs.append(m)
    return msgs


def set_rig_hash(gs: GainSet) -> bytes:
    """The rig-model hash a set was designed for, as ``command_t.expect_rig_model_hash``.

    Parameters
    ----------
    gs : GainSet
        The gain set.

    Returns
    -------
    bytes
        Its ``[meta] model_sha256`` as 32 bytes, what an OP_COMMIT_GAINS (and an OP_ARM) names.
    """
    return bytes.fromhex(gs.meta["model_sha256"])


def _wrong_set(gs: GainSet, got: bytes, where: str) -> WrongGainSet:
    return WrongGainSet(
        f"upload of {gs.name}: the firmware reports gain set {got.hex()[:16]} "
        f"active ({where}), not the uploaded {gs.set_hash().hex()[:16]}"
    )


def check_rig(client: Client, gs: GainSet, status=None) -> None:
    """Refuse (:class:`WrongRig`, exit 2) a gain set designed for another rig.

    The set's ``[meta] model_sha256`` must be the rig-model hash the firmware reports in
    ``status_t``: a set designed for another rig must never be flown on this one.

    Parameters
    ----------
    client : Client
        The link (a status is asked for on it when none is given).
    gs : GainSet
        The set whose ``model_sha256`` is compared.
    status : status_t or None
        A status already received (None: ask the firmware for one).
    """
    if status is None:
        status, _ = client.wait_status(client.timeout_s, want_telemetry=False)
    fw = bytes(status.rig_model_hash)
    want = gs.meta["model_sha256"]
    if fw == bytes(len(fw)):
        raise WrongRig(
            f"gain set {gs.name}: the firmware reports no rig-model hash (built before "
            f"status_t carried one?); refusing a set designed for rig {want[:16]}"
        )
    if fw.hex() != want:
        raise WrongRig(
            f"gain set {gs.name} was designed for rig model {gs.meta['model_name']} "
            f"({want[:16]}), the firmware runs rig model {fw.hex()[:16]}: refusing "
            f"(design a set from the firmware's model file)"
        )


def upload_gainset(client: Client, gs: GainSet, log=None, verify_status: bool = True) -> object:
    """Check the rig (:func:`check_rig`), stage every entry, commit, and check what is active.

    Parameters
    ----------
    client : Client
        The link to the firmware.
    gs : GainSet
        The set to upload.
    log : callable(str) or None
        Progress lines (default: the client's log).
    verify_status : bool
        Also ask for a fresh ``status_t`` after the commit and check that it names the set.

    Returns
    -------
    ack_t
        The commit's ack, once it echoes this set's hash (else :class:`WrongGainSet`; a
        refused entry or commit is :class:`Refused` with the firmware's reason).
    """
    log = log or client.log
    check_rig(client, gs)
    cmd = type(new_message("command_t"))
    msgs = gain_entry_messages(gs)
    for m in msgs:
        what = f"gain entry {m.entry_index + 1}/{m.entry_count}"
        ack = client.request(GAIN_ENTRY, m, what)
        if ack.result != 0:
            raise Refused(refusal_text(f"upload of {gs.name} ({what})", ack))
        log(f"{what} staged")
    # the commit names the rig the set was designed for: the firmware refuses it for another
    ack = client.command(cmd.OP_COMMIT_GAINS, "commit", expect_rig_model_hash=set_rig_hash(gs))
    if ack.result != 0:
        raise Refused(refusal_text(f"commit of {gs.name}", ack))
    if bytes(ack.active_gain_hash) != gs.set_hash():
        raise _wrong_set(gs, bytes(ack.active_gain_hash), "commit ack")
    if verify_status:
        status, _ = client.wait_status(client.timeout_s, want_telemetry=False)
        if bytes(status.gain_set_hash) != gs.set_hash():
            raise _wrong_set(gs, bytes(status.gain_set_hash), "status after the commit")
    return ack
