"""Rerun recordings (``.rrd``) of runs and telemetry, written in batched columns.

One :class:`RrdWriter` per recording. ``write_columns`` sends whole columns with
``send_columns`` (one call per entity per batch, never one per sample), so it keeps up with a
1 kHz telemetry stream. Entities::

    plant/{h,alpha,beta}          true state of the simulated rig (when known)
    estimate/{h,alpha}            the firmware's observer estimate
    measured/{h,alpha}            what the encoders gave the firmware
    flap/{command,applied}        controller output and shaped servo command [deg]
    safety/{state,trip_reason}    safety state machine

The blueprint puts plunge, pitch, flap and safety in four stacked time-series views.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

# entity -> (column, scale, unit label)
ENTITIES = {
    "plunge/true_mm": ("h_m", 1e3),
    "plunge/estimated_mm": ("xhat_0", 1e3),
    "plunge/measured_mm": ("y_h_m", 1e3),
    "pitch/true_deg": ("alpha_rad", 180 / math.pi),
    "pitch/estimated_deg": ("xhat_1", 180 / math.pi),
    "pitch/measured_deg": ("y_alpha_rad", 180 / math.pi),
    "flap/true_deg": ("beta_rad", 180 / math.pi),
    "flap/command_deg": ("flap_cmd_rad", 180 / math.pi),
    "flap/applied_deg": ("flap_applied_rad", 180 / math.pi),
    "safety/state": ("safety_state", 1.0),
    "safety/trip_reason": ("trip_reason", 1.0),
    "airspeed/mps": ("U_mps", 1.0),
    # telemetry logged by `aeroctl log` (firmware counters, for gap and error checks)
    "link/tick": ("tick", 1.0),
    "link/frames_dropped": ("frames_dropped_count", 1.0),
    "link/auth_failures": ("auth_failure_count", 1.0),
}


# rerun warns on stderr when a file sink writes no footer; a recorder that says what is wrong
# in one line (aeroctl log) does not want it. Its Rust log filter is read once, when rerun is
# first imported, from RUST_LOG; a filter the user set is left alone.
_FOOTER_NOTICE_OFF = "warn,re_log_encoding::rrd::file_sink=error"


def quiet_footer_notice() -> None:
    """Before rerun is first imported: keep its "no footer" warning off stderr (see
    :class:`RrdWriter`'s ``footer``)."""
    import os
    import sys

    if "rerun_bindings" not in sys.modules and "RUST_LOG" not in os.environ:
        os.environ["RUST_LOG"] = _FOOTER_NOTICE_OFF


class RrdWriter:
    """Write a rerun recording to a file in column batches."""

    def __init__(self, path: str | Path, app_id: str = "aeroctl", recording_name: str = "", footer: bool = True):
        """``footer``: end the file with rerun's chunk manifest (random access for the viewer).
        rerun's file sink keeps a manifest entry of each chunk in memory until the file is
        closed (~300 B per entity and batch: 7 MiB an hour of 100 Hz telemetry in 2 s batches),
        so a recorder that runs for hours passes False: its memory stays flat, the file is a
        valid recording without the manifest (``rerun rrd optimize`` compacts it and adds one)."""
        if not footer:
            quiet_footer_notice()
        import rerun as rr
        import rerun.blueprint as rrb

        self._rr = rr
        self.path = Path(path)
        self.rec = rr.RecordingStream(app_id)
        self.rec.save(str(self.path), write_footer=footer)
        if recording_name:
            self.rec.send_recording_name(recording_name)
        self.rec.send_blueprint(
            rrb.Blueprint(
                rrb.Vertical(
                    rrb.TimeSeriesView(origin="plunge", name="plunge h [mm]"),
                    rrb.TimeSeriesView(origin="pitch", name="pitch α [deg]"),
                    rrb.TimeSeriesView(origin="flap", name="flap β [deg]"),
                    rrb.Horizontal(
                        rrb.TimeSeriesView(origin="safety", name="safety"),
                        rrb.TimeSeriesView(origin="airspeed", name="airspeed [m/s]"),
                    ),
                ),
                collapse_panels=True,
            )
        )
        self.rows = 0

    def write_columns(self, cols, time_col: str = "t_s", tick_col: str | None = "tick") -> None:
        """Send one batch: ``cols`` maps names (as in :data:`ENTITIES`) to equal-length arrays."""
        rr = self._rr
        names = cols.dtype.names if hasattr(cols, "dtype") and cols.dtype.names else list(cols)
        t = np.asarray(cols[time_col], dtype=float)
        if len(t) == 0:
            return
        idx = [rr.TimeColumn("time", duration=t)]
        if tick_col and tick_col in names:
            idx.append(rr.TimeColumn("tick", sequence=np.asarray(cols[tick_col], dtype=np.int64)))
        for entity, (col, k) in ENTITIES.items():
            if col in names:
                v = np.asarray(cols[col], dtype=float) * k
                self.rec.send_columns(entity, indexes=idx, columns=rr.Scalars.columns(scalars=v))
        self.rows += len(t)

    def wait_written(self) -> None:
        """Block until everything sent so far is on the file. rerun's file sink writes on its own
        thread from an unbounded queue, so a producer faster than it piles the chunks up in
        memory; waiting before each new batch keeps at most one batch in that queue."""
        self.rec.flush()

    def close(self) -> None:
        self.rec.flush()
        self.rec.disconnect()


def write_run_rrd(run, path, name: str = "") -> Path:
    """A whole recorded run as one ``.rrd``.

    Parameters
    ----------
    run : Run
        The run's columns (:func:`aeroctl.runfile.read_run`).
    path : str or Path
        The ``.rrd`` to write.
    name : str
        Recording name shown by the viewer.

    Returns
    -------
    Path
        ``path``.
    """
    w = RrdWriter(path, recording_name=name)
    w.write_columns(run.records)
    w.close()
    return Path(path)


def read_rrd_scalars(path) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """Read back every scalar entity of a ``.rrd``: entity -> (time [s], values), time-sorted.

    Parameters
    ----------
    path : str or Path
        The recording.

    Returns
    -------
    dict of str to (numpy.ndarray, numpy.ndarray)
        Entity path to its times [s] and values.
    """
    import warnings

    import rerun.chunk as rc

    acc: dict[str, list] = {}
    with warnings.catch_warnings():
        # the logger's recordings have no manifest (RrdWriter's footer); stream() scans the file
        warnings.filterwarnings("ignore", message="RRD file has no footer")
        reader = rc.RrdReader(str(path))
    for ch in reader.stream():
        if "time" not in ch.timeline_names:
            continue
        rb = ch.to_record_batch()
        names = rb.schema.names
        scol = next((n for n in names if n.endswith("Scalars:scalars")), None)
        if scol is None:
            continue
        tt = rb.column(names.index("time")).to_numpy()
        tt = tt.astype("timedelta64[ns]").astype(np.int64) / 1e9 if tt.dtype.kind == "m" else tt / 1e9
        vals = np.array(
            [v[0] if v is not None and len(v) else np.nan for v in rb.column(names.index(scol)).to_pylist()],
            dtype=float,
        )
        acc.setdefault(str(ch.entity_path).lstrip("/"), []).append((tt, vals))
    out = {}
    for ent, parts in acc.items():
        t = np.concatenate([p[0] for p in parts])
        v = np.concatenate([p[1] for p in parts])
        order = np.argsort(t, kind="stable")
        out[ent] = (t[order], v[order])
    return out
