#!/usr/bin/env python3
"""Open-loop LCO onset against the release: the lowest airspeed at which a release does not die out.

For each initial condition the wing is released open loop (nonlinear cam, Coulomb friction of
the model file) on a grid of airspeeds, 20 s each, on the lockstep runner; the onset is the
lowest grid speed whose verdict is ``lco`` or ``diverged`` (``aeroctl.analysis.classify``),
refined by bisection to 0.05 m/s. Compare Block & Gilliatt's Coulomb predictions: LCO from
13.75 m/s for a 0.01 m plunge release and from 14.5 m/s for a 0.0875 rad pitch release, and the
Coulomb flutter speed 14.9 m/s (``aeroctl flutter --model gains/models/nata-1997-coulomb.toml``
gives this model's linear friction-free flutter speed).

    .venv/bin/python tools/lco_onset.py --model gains/models/nata-1997-coulomb.toml --json
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "groundstation"))

from aeroctl.errors import UserError  # noqa: E402
from aeroctl.simrun import Scenario, run_scenario  # noqa: E402

RELEASES = {"h=0.01": (0.01, 0.0), "alpha=0.0875": (0.0, 0.0875)}
GROWS = ("lco", "diverged")


def verdict(model: str, U: float, h: float, a: float, tmp: Path, duration: float) -> str:
    sc = Scenario(
        name="onset",
        model=model,
        open_loop=True,
        gains=None,
        speed_mps=U,
        ic_h_m=h,
        ic_alpha_rad=a,
        duration_s=duration,
        cam="nonlinear",
        friction="coulomb",
    )
    _, res = run_scenario(sc, tmp / f"{h}-{a}-{U}")
    return res["verdict"]


def onset(model, h, a, lo, hi, step, duration, tmp):
    grid, u = [], lo
    while u <= hi + 1e-9:
        grid.append(round(u, 6))
        u += step
    seen = {}
    for U in grid:
        seen[U] = verdict(model, U, h, a, tmp, duration)
        if seen[U] in GROWS:
            break
    else:
        return None, seen
    top = U
    bot = grid[grid.index(U) - 1] if grid.index(U) > 0 else None
    if bot is None:
        return top, seen
    while top - bot > 0.05:
        mid = round(0.5 * (top + bot), 6)
        seen[mid] = verdict(model, mid, h, a, tmp, duration)
        if seen[mid] in GROWS:
            top = mid
        else:
            bot = mid
    return top, seen


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--model", default="gains/models/nata-1997-coulomb.toml")
    p.add_argument("--umin", type=float, default=12.0)
    p.add_argument("--umax", type=float, default=16.0)
    p.add_argument("--step", type=float, default=0.25)
    p.add_argument("--duration", type=float, default=20.0)
    p.add_argument("--json", action="store_true")
    a = p.parse_args(argv)
    try:
        out = {"model": a.model, "duration_s": a.duration, "onset_mps": {}, "verdicts": {}}
        with tempfile.TemporaryDirectory() as d:
            for name, (h, al) in RELEASES.items():
                u, seen = onset(a.model, h, al, a.umin, a.umax, a.step, a.duration, Path(d))
                out["onset_mps"][name] = u
                out["verdicts"][name] = {str(k): v for k, v in sorted(seen.items())}
    except UserError as exc:
        print(f"lco_onset: error: {exc}", file=sys.stderr)
        return 2
    if a.json:
        print(json.dumps(out, indent=2))
    else:
        for k, v in out["onset_mps"].items():
            print(f"{k:14} onset {'none in range' if v is None else f'{v:.2f} m/s'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
