"""Re-derive what a gain-set file claims instead of trusting it.

A file's ``[[entry]] checks`` numbers and its airspeed intervals are text anyone can edit (and
the content hash is no signature: it can be recomputed). So the ground station recomputes,
from the file's own matrices and the rig model it names, the closed loop the firmware would
fly: the plant at airspeed U (ZOH at the set's tick) with the entry's quantised observer and
feedback (``aeroctl.closedloop.observer_loop_matrix``), at the design airspeed and across the
whole stated interval [lo, hi) (its ends and at least every ``STEP_MPS``, ``hi`` itself
excluded as the interval is half-open). A set is refused when that loop is not Schur stable
anywhere in an interval, when the observer or the regulator alone is not, or when the file's
``loop_spectral_radius_quantised`` is not what its matrices give. The rig model is the file
``[meta] model_file`` names, as it is now. Results are cached per (content hash, model hash)
within a process and on disk (``build/cache/setcheck/<content>-<model>.ok``, written only after
a set passed), so the ops verbs pay the recomputation (numpy, scipy, a few seconds) once per set;
``make test`` fills it for the committed sets (``python -m aeroctl.setcheck FILE...``).
"""

from __future__ import annotations

import math
from pathlib import Path

from .errors import UserError

STEP_MPS = 1.0  # sample spacing inside an interval (at least 4 points per entry)
END_INSET_MPS = 1e-3  # the last point is hi - this (the interval is half-open)
CHECK_TOL = 1e-7  # |stated - recomputed| spectral radius allowed


def main(argv=None) -> int:
    """``python -m aeroctl.setcheck FILE...``: verify gain sets (and fill the cache).

    Parameters
    ----------
    argv : list of str, optional
        The files (default: the command line's).

    Returns
    -------
    int
        0 when every set passed, 2 after the first one refused (one line on stderr).
    """
    import sys

    from .gainset import load_gainset

    for f in sys.argv[1:] if argv is None else argv:
        try:
            load_gainset(f)
        except UserError as exc:
            print(f"setcheck: error: {exc}", file=sys.stderr)
            return 2
    return 0


def _rig_for(gs, rig=None):
    from .model import load_model
    from .paths import REPO_ROOT

    if rig is not None:
        return rig
    # the rig as its model file describes it now (which may have been revised since the design:
    # then the check is against today's model, which is the one that matters)
    mp = Path(gs.meta["model_file"])
    return load_model(mp if mp.is_absolute() else REPO_ROOT / mp)


def sample_speeds(lo: float, hi: float) -> list[float]:
    """Points of [lo, hi) where the loop is evaluated: lo, every STEP_MPS or finer, hi - inset.

    Parameters
    ----------
    lo, hi : float
        The interval [m/s].

    Returns
    -------
    list of float
        At least four airspeeds, increasing.
    """
    last = max(lo, hi - END_INSET_MPS)
    n = max(4, math.ceil((last - lo) / STEP_MPS) + 1)
    return [lo + (last - lo) * k / (n - 1) for k in range(n)]


def verify_gainset(gs, rig=None) -> None:
    """Raise :class:`UserError` naming the entry and airspeed where the set is not what it says.

    Parameters
    ----------
    gs : aeroctl.gainset.GainSet
        The parsed set.
    rig : aeroctl.model.RigModel, optional
        The rig to check against (default: the model file the set names, as it is now).
    """
    rig = _rig_for(gs, rig)
    key = (gs.content_sha256, rig.content_sha256)
    if key in _VERIFIED:
        return
    mark = _cache_file(key)
    if mark is not None and mark.is_file():
        _VERIFIED.add(key)
        return
    _verify(gs, rig)
    _VERIFIED.add(key)
    if mark is not None:
        try:
            mark.parent.mkdir(parents=True, exist_ok=True)
            mark.write_text(f"{gs.source}: stable over every stated interval (setcheck {CHECK_VERSION})\n")
        except OSError:
            pass  # a read-only checkout: verify again next time


CHECK_VERSION = 1


def _cache_file(key):
    from .paths import BUILD_DIR

    return BUILD_DIR / "cache" / "setcheck" / f"v{CHECK_VERSION}-{key[0][:32]}-{key[1][:32]}.ok"


_VERIFIED: set[tuple[str, str]] = set()


def _verify(gs, rig) -> None:
    from .closedloop import entry_arrays, observer_loop_matrix, plant_discrete, spectral_radius

    src = gs.source
    for k, e in enumerate(gs.entries):
        where = f"gain set {src}: [[entry]] {k}"
        c = entry_arrays(e, quantised=True)
        rho_obs = spectral_radius(c["Phi"] - c["L"] @ c["C"])
        rho_reg = spectral_radius(c["Phi"] - c["Gamma"] @ c["K"])
        if not (rho_obs < 1.0 and rho_reg < 1.0):
            raise UserError(
                f"{where}: the quantised observer (radius {rho_obs:.6g}) or regulator "
                f"(radius {rho_reg:.6g}) is not stable"
            )

        def loop(u):
            Phi, Gamma, C = plant_discrete(rig, u, gs.tick_hz, gs.n_states)
            return spectral_radius(observer_loop_matrix(Phi, Gamma, C, c))

        rho_d = loop(e.design_airspeed_mps)
        stated = e.checks["loop_spectral_radius_quantised"]
        if not abs(stated - rho_d) <= CHECK_TOL:
            raise UserError(
                f"{where}: checks.loop_spectral_radius_quantised = {stated!r}, but the "
                f"entry's matrices give {rho_d:.12g} at {e.design_airspeed_mps} m/s "
                "(the file's checks were edited)"
            )
        for u in sample_speeds(e.airspeed_lo_mps, e.airspeed_hi_mps):
            r = loop(u)
            if not r < 1.0:
                raise UserError(
                    f"{where}: the closed loop is unstable at {u:.3f} m/s (spectral radius "
                    f"{r:.6f}) inside the stated interval [{e.airspeed_lo_mps}, "
                    f"{e.airspeed_hi_mps}) m/s"
                )


if __name__ == "__main__":
    raise SystemExit(main())
