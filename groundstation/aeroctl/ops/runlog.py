"""A run recorded by ``aeroctl log`` read back as a :class:`aeroctl.runfile.Run`, from its LCM
event log (exact) or, without one, from its ``.rrd``, so ``aeroctl.plots`` can draw it.

The firmware does not know the true plant state, so ``h_m`` / ``alpha_rad`` are the measured
(encoder) values; the observer estimate is ``xhat_*`` as in a simulated run.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ..errors import UserError
from ..runfile import Run
from .logger import N_XHAT, BatchDecoder, telemetry_columns


def _records(cols: dict) -> np.ndarray:
    n = len(cols["t_s"])
    names = list(cols)
    rec = np.zeros(n, dtype=[(k, "i8" if k == "tick" else "f8") for k in names])
    for k in names:
        rec[k] = cols[k]
    return rec


def _from_lcm_log(path: Path) -> tuple[dict, dict]:
    import lcm

    from ..link import load_channels, unpack_name

    table = load_channels()
    tlm = BatchDecoder(table.get("AEROCTL_TELEMETRY").msg_class)
    st = table.get("AEROCTL_STATUS").msg_class
    rows, meta = [], {}
    try:
        log = lcm.EventLog(str(path), "r")
    except (OSError, ValueError) as exc:
        raise UserError(f"{path}: cannot read LCM log: {exc}") from None
    try:
        for ev in log:
            if ev.channel == "AEROCTL_TELEMETRY":
                if tlm.accept(ev.data):
                    rows.append(ev.data)
            elif ev.channel == "AEROCTL_STATUS":
                s = st.decode(ev.data)
                meta["gain_set_name"] = unpack_name(s.gain_set_name)
                meta["gain_set_hash"] = bytes(s.gain_set_hash).hex()
                if s.tick_rate_hz > 0:
                    meta["tick_rate_hz"] = float(s.tick_rate_hz)
    except (OSError, ValueError):
        pass  # a log cut short: keep what was read
    if not rows:
        raise UserError(f"{path}: no telemetry in the LCM log")
    return telemetry_columns(tlm.decode(rows), meta.get("tick_rate_hz")), meta


def _from_rrd(path: Path) -> dict:
    from ..rrd import ENTITIES, read_rrd_scalars

    sc = read_rrd_scalars(path)
    if "link/tick" not in sc:
        raise UserError(f"{path}: no telemetry (entity link/tick) in the recording")
    t, _ = sc["link/tick"]
    cols = {"t_s": t}
    for ent, (col, k) in ENTITIES.items():
        if ent in sc and len(sc[ent][1]) == len(t):
            cols[col] = sc[ent][1] / k
    cols["tick"] = np.rint(cols["tick"]).astype(np.int64)
    return cols


def load_recorded_run(run_dir: str | Path, source: str = "auto") -> Run:
    """The telemetry of a run folder recorded by ``aeroctl log``, as a :class:`Run`.

    Parameters
    ----------
    run_dir : str or Path
        The run folder.
    source : str
        ``"auto"`` (``lcm.log`` preferred, ``telemetry.rrd`` otherwise), ``"lcm"`` or
        ``"rrd"``.

    Returns
    -------
    Run
        One row per telemetry frame, columns by telemetry field, ``h_m``/``alpha_rad`` the
        measured values (the rig's true state is not known) and every ``xhat_i`` (NaN where
        not sent); ``meta["source"]`` names the file read.
    """
    d = Path(run_dir)
    if not d.is_dir():
        raise UserError(f"run folder {d} {'is not a folder' if d.exists() else 'not found'}")
    log, rrd = d / "lcm.log", d / "telemetry.rrd"
    meta = {"source": ""}
    if source in ("auto", "lcm") and log.exists():
        cols, m = _from_lcm_log(log)
        meta.update(m, source=str(log))
    elif source in ("auto", "rrd") and rrd.exists():
        cols = _from_rrd(rrd)
        meta["source"] = str(rrd)
    else:
        raise UserError(f"run folder {d}: no {'lcm.log or telemetry.rrd' if source == 'auto' else source} recording")
    cols = dict(cols)
    cols["h_m"] = cols.get("y_h_m", np.full(len(cols["t_s"]), np.nan))
    cols["alpha_rad"] = cols.get("y_alpha_rad", np.full(len(cols["t_s"]), np.nan))
    for i in range(N_XHAT):
        cols.setdefault(f"xhat_{i}", np.full(len(cols["t_s"]), np.nan))
    return Run(d, meta, _records(cols))
