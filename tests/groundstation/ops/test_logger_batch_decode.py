"""The logger decodes telemetry a batch at a time with one np.frombuffer: the values
are those of the generated LCM decode, and a message of the wrong size or type is refused."""

from __future__ import annotations

import numpy as np

from aeroctl.link import load_channels, new_message
from aeroctl.ops.logger import BatchDecoder, TLM_FIELDS, telemetry_columns, telemetry_row


def _messages(n):
    rng = np.random.default_rng(1)
    out = []
    for k in range(n):
        m = new_message("telemetry_t")
        m.tick, m.time_us, m.n_states = k + 1, 1000 * (k + 1), 12
        m.enc_raw_counts = [int(rng.integers(0, 65536)), int(rng.integers(0, 65536))]
        m.y_plunge_m, m.y_pitch_rad = float(np.float32(rng.normal(0, 0.01))), float(np.float32(rng.normal()))
        m.flap_cmd_rad = float(np.float32(rng.normal()))
        m.xhat = [float(np.float32(v)) for v in rng.normal(size=16)]
        m.safety_state, m.trip_reason = 2, int(rng.integers(0, 10))
        m.error_bits, m.frames_dropped_count = int(rng.integers(0, 2**31)), k
        m.auth_failure_count = -k
        out.append(m)
    return out


def test_batch_decode_equals_the_generated_decode():
    cls = load_channels().get("AEROCTL_TELEMETRY").msg_class
    msgs = _messages(50)
    blobs = [m.encode() for m in msgs]
    dec = BatchDecoder(cls)
    assert all(dec.accept(b) for b in blobs)
    rec = dec.decode(blobs)
    ref = telemetry_columns([telemetry_row(cls.decode(b)) for b in blobs])
    got = telemetry_columns(rec)
    assert set(got) == set(ref)
    for k in ref:
        np.testing.assert_array_equal(got[k], ref[k], err_msg=k)
    assert rec["enc_raw_counts"].tolist() == [m.enc_raw_counts for m in msgs]
    assert len(TLM_FIELDS) < len(rec.dtype.names)


def test_batch_decoder_refuses_a_short_or_foreign_message():
    table = load_channels()
    dec = BatchDecoder(table.get("AEROCTL_TELEMETRY").msg_class)
    good = _messages(1)[0].encode()
    assert dec.accept(good)
    assert not dec.accept(good[:-1])
    assert not dec.accept(good + b"\0")
    assert not dec.accept(bytes([good[0] ^ 1]) + good[1:])  # another fingerprint
    status = new_message("status_t").encode()
    assert not dec.accept(status)
