"""The nonlinear figure of a gain set: the airspeeds at which it holds a fixed set of releases.

Linear analysis (:mod:`aeroctl.closedloop`) says where the loop's eigenvalues are stable; it
cannot see the servo's travel and rate limits, the firmware's rate shaping and quantisation,
the observer's start or the stall and stops. ``held_range_mps`` is measured instead on the loop
that flies: the firmware's host build (float and fixed) against the nonlinear plant in lockstep
(:func:`aeroctl.simrun.run_scenario`), for every release in :data:`RELEASES`:

==================  =========  =============  ===========================================
release             h [m]      alpha [rad]    why
==================  =========  =============  ===========================================
plunge +10 mm        0.010      0             the showcase release, both signs
plunge -10 mm       -0.010      0
pitch +5 deg         0          0.0875        the paper's pitch release, both signs
pitch -5 deg         0         -0.0875
paper 31.4 m/s      -0.007     -0.0875        the paper's combined release at 31.4 m/s
==================  =========  =============  ===========================================

A release *holds* at U when the run (linear cam, Coulomb friction of the model file, hard
stops on, :data:`HOLD_DURATION_S` seconds) ends ``decayed`` (|h|, |alpha| below 5 % of their
largest value for good before the end) or ``decaying`` (the envelope still shrinking at the
end: at 1-3 m/s the flap has almost no authority and the pitch mode decays at its structural
rate, ~0.3/s), with no trip, stall or stop (:func:`aeroctl.analysis.classify`). The set holds at U when
every release holds in both numeric builds, and the firmware armed in every run (a run it
refused to arm in, e.g. above its 40 m/s airspeed ceiling, holds nothing). The held range is the
interval of such speeds that contains the most design speeds (the widest if none does): a grid walk (:data:`GRID_STEP_MPS`) brackets each end and
bisection refines it to :data:`TOL_MPS`. ``aeroctl sim --gains SET --speed U --ic h=..,alpha=..``
runs the same check by hand (same runner, same verdict).
"""

from __future__ import annotations

import math
import tempfile
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field
from pathlib import Path

from .errors import UserError

RELEASES = (
    ("plunge +10 mm", 0.010, 0.0),
    ("plunge -10 mm", -0.010, 0.0),
    ("pitch +5 deg", 0.0, 0.0875),
    ("pitch -5 deg", 0.0, -0.0875),
    ("paper 31.4 m/s", -0.007, -0.0875),
)
HOLD_DURATION_S = 4.0
HOLDING_VERDICTS = ("decayed", "decaying")
GRID_STEP_MPS = 1.0
TOL_MPS = 0.05
NUMERICS = ("float", "fixed")
RANGE_FLOOR_MPS = 0.5
RANGE_CEIL_MPS = 50.0


def releases_doc() -> list:
    """The release set as it is written into a gain-set file and ``--json``.

    Returns
    -------
    list of dict
        One ``{"name", "h_m", "alpha_rad"}`` per release of :data:`RELEASES`, in order.
    """
    return [{"name": n, "h_m": h, "alpha_rad": a} for n, h, a in RELEASES]


@dataclass
class HeldRange:
    """Result of :func:`held_range`."""

    held_range_mps: list | None
    ranges_mps: list
    first_failure_above: dict | None = None
    first_failure_below: dict | None = None
    runs: int = 0
    notes: list = field(default_factory=list)

    def to_json(self) -> dict:
        return {
            "held_range_mps": self.held_range_mps,
            "held_ranges_mps": self.ranges_mps,
            "held_failure_above": self.first_failure_above,
            "held_failure_below": self.first_failure_below,
            "held_runs": self.runs,
            "held_releases": releases_doc(),
            "held_duration_s": HOLD_DURATION_S,
            "held_numeric": list(NUMERICS),
            "held_notes": self.notes,
        }


class _Checker:
    """Runs releases at airspeeds (memoised) for one gain-set file."""

    def __init__(self, gains: str | Path, model: str | Path | None, numerics, workers: int):
        from .simrun import ensure_runner

        self.gains, self.model = str(gains), model
        self.numerics = tuple(numerics)
        for nm in self.numerics:
            ensure_runner(nm)
        self.tmp = tempfile.TemporaryDirectory(prefix="aeroctl-held-")
        self.cache: dict = {}
        self.runs = 0
        self.workers = max(1, workers)

    def _one(self, U: float, k: int, numeric: str) -> dict:
        from .simrun import Scenario, run_scenario

        name, h, a = RELEASES[k]
        sc = Scenario(
            name=f"held-{k}",
            gains=self.gains,
            speed_mps=U,
            ic_h_m=h,
            ic_alpha_rad=a,
            duration_s=HOLD_DURATION_S,
            numeric=numeric,
        )
        if self.model:
            sc.model = str(self.model)
        out = Path(self.tmp.name) / f"{numeric}-{k}-{U!r}"
        run, res = run_scenario(sc, out)
        for f in out.iterdir():
            f.unlink()
        out.rmdir()
        # a run the firmware never armed in (airspeed not covered, above its ceiling) holds
        # nothing, even if the wing decays by itself
        verdict = res["verdict"] if res["armed"] else "never armed"
        return {
            "release": name,
            "h_m": h,
            "alpha_rad": a,
            "numeric": numeric,
            "verdict": verdict,
            "airspeed_mps": U,
            "trip": res["tripped"]["reason"] if res["tripped"] else None,
            "settling_time_s": res["settling_time_s"],
            "max_abs_flap_deg": res["max_abs_flap_deg"],
        }

    def holds(self, U: float):
        """(True, None) if every release holds at U in every build, else (False, first failure)."""
        U = round(float(U), 6)
        if U in self.cache:
            return self.cache[U]
        jobs = [(k, nm) for nm in self.numerics for k in range(len(RELEASES))]
        with ThreadPoolExecutor(self.workers) as pool:
            results = list(pool.map(lambda j: self._one(U, *j), jobs))
        self.runs += len(results)
        fail = next((r for r in results if r["verdict"] not in HOLDING_VERDICTS), None)
        self.cache[U] = (fail is None, fail)
        return self.cache[U]


def held_range(
    gains: str | Path,
    design_speeds_mps,
    lo: float = RANGE_FLOOR_MPS,
    hi: float = RANGE_CEIL_MPS,
    model: str | Path | None = None,
    numerics=NUMERICS,
    workers: int = 2,
    progress=None,
) -> HeldRange:
    """The interval of airspeeds in [lo, hi] at which the set holds every release.

    Parameters
    ----------
    gains : str or Path
        The gain-set file (the runner flies the file as the firmware would).
    design_speeds_mps : list of float
        The set's design speeds; the interval containing most of them is reported (ties: the
        first).
    lo, hi : float
        Search limits [m/s]; an end that reaches a limit is reported as that limit.
    model : str or Path or None
        Plant model file (default: the scenario default, the committed model).
    numerics : tuple of str
        The firmware builds that must each hold every release (``"float"``, ``"fixed"``).
    workers : int
        Runner processes at once for the releases of one airspeed.
    progress : callable(i, n, U) or None
        Called after each grid airspeed (not during the bisection of the ends).

    Returns
    -------
    HeldRange
        The chosen interval (None when no airspeed holds), every holding interval of the grid,
        the first failing release just outside each end, notes and the number of runs.
    """
    if not (math.isfinite(lo) and math.isfinite(hi) and 0 < lo < hi <= 60):
        raise UserError(f"held range search limits must satisfy 0 < lo < hi <= 60, got [{lo}, {hi}]")
    ck = _Checker(gains, model, numerics, workers)
    try:
        n = int(math.floor((hi - lo) / GRID_STEP_MPS + 1e-9))
        grid = [round(lo + i * GRID_STEP_MPS, 6) for i in range(n + 1)]
        if grid[-1] < hi:
            grid.append(hi)
        ok = []
        for i, U in enumerate(grid):
            ok.append(ck.holds(U)[0])
            if progress:
                progress(i + 1, len(grid), U)
        ranges, fails = [], []
        i = 0
        while i < len(grid):
            if not ok[i]:
                i += 1
                continue
            j = i
            while j + 1 < len(grid) and ok[j + 1]:
                j += 1
            a, fa = (grid[i], None) if i == 0 else _bisect(ck, grid[i - 1], grid[i])
            b, fb = (grid[j], None) if j == len(grid) - 1 else _bisect(ck, grid[j + 1], grid[j])
            ranges.append([a, b])
            fails.append((fa, fb))
            i = j + 1
        # the interval with the most design speeds; if none holds at a design speed, the widest
        best, score = None, (-1, -1.0)
        for k, r in enumerate(ranges):
            s = (sum(1 for u in design_speeds_mps if r[0] <= u <= r[1]), r[1] - r[0])
            if s > score:
                best, score = k, s
        res = HeldRange(held_range_mps=ranges[best] if best is not None else None, ranges_mps=ranges, runs=0)
        if best is not None:
            res.first_failure_below, res.first_failure_above = fails[best]
            if ranges[best][0] <= lo:
                res.notes.append(f"holds down to the search start {lo} m/s (lower end not reached)")
            if ranges[best][1] >= hi:
                res.notes.append(f"holds up to the search end {hi} m/s (upper end not reached)")
        else:
            res.notes.append("holds the releases at no airspeed of the search")
        res.runs = ck.runs
        return res
    finally:
        ck.tmp.cleanup()


def _bisect(ck: _Checker, bad: float, good: float):
    """Refine the boundary between a failing and a holding airspeed to TOL_MPS; returns the
    holding end and the failure found just outside it."""
    fail = ck.holds(bad)[1]
    while abs(good - bad) > TOL_MPS:
        mid = round(0.5 * (good + bad), 6)
        ok, f = ck.holds(mid)
        if ok:
            good = mid
        else:
            bad, fail = mid, f
    return good, fail


def valid_interval(stable_mps, held_mps):
    """A set's valid interval: the intersection of its linear and nonlinear figures.

    Parameters
    ----------
    stable_mps : list of float or None
        The linear stable range [lo, hi] (:func:`aeroctl.closedloop.sweep_gainset`).
    held_mps : list of float or None
        The nonlinear held range [lo, hi] (:func:`held_range`).

    Returns
    -------
    list of float or None
        [max of the lower ends, min of the upper ends], or None if they do not overlap or
        either is missing.
    """
    if not stable_mps or not held_mps:
        return None
    a, b = max(stable_mps[0], held_mps[0]), min(stable_mps[1], held_mps[1])
    return [a, b] if a < b else None
