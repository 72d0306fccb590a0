"""Campaigns of many scenarios: airspeed x initial condition grids (``aeroctl sweep``) and
random draws with parameter spreads (``aeroctl montecarlo``), over every core or on a Dask
cluster, with a summary table and a verdict map over speed and amplitude.

Each campaign is a list of :class:`aeroctl.simrun.Scenario`; it is cut into chunks and every
chunk is one call of :func:`aeroctl.simrun.run_batch` (one runner process, no run files). On
this machine the chunks run on ``workers`` threads (the work is in the runner processes, so
threads keep every core busy); with ``dask`` they are Dask futures on a
``distributed.Client``: ``"local"`` starts a ``LocalCluster`` of ``workers`` processes, any
other value is a scheduler address. A remote Dask worker needs the repository built at the
same path (the runner, the model and gain files; a shared file system does it).

Parameter spreads perturb numeric keys of the model file (``pitch_stiffness_nm_per_rad=10%``
draws the key uniformly within +-10 % of its value), one model file per run in the work
folder.
"""

from __future__ import annotations

import math
import re
import sys
import tempfile
import threading
from concurrent.futures import ThreadPoolExecutor, as_completed
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

from .errors import UserError
from .simrun import Scenario, run_batch

VERDICTS = ("decayed", "decaying", "lco", "diverged", "tripped")
# Colour-blind-safe, told apart in grey too (Okabe-Ito).
VERDICT_COLOURS = {
    "decayed": "#009E73",
    "decaying": "#56B4E9",
    "lco": "#E69F00",
    "diverged": "#D55E00",
    "tripped": "#000000",
}
VERDICT_MARKERS = {"decayed": "o", "decaying": "s", "lco": "D", "diverged": "X", "tripped": "^"}


def parse_range(text: str, what: str) -> list[float]:
    """``A:B:STEP`` (inclusive) or ``A,B,C`` -> sorted values; a one-line error otherwise.

    Parameters
    ----------
    text : str
        The option's text, e.g. ``10:20:2`` or ``0.005,0.01``.
    what : str
        The option, as the errors name it (``"--speeds"``).

    Returns
    -------
    list of float
        The distinct values, increasing (at most 100000).
    """
    try:
        if ":" in text:
            parts = [float(p) for p in text.split(":")]
            if len(parts) != 3:
                raise ValueError
            a, b, step = parts
            if not (step > 0 and b >= a):
                raise UserError(f"{what}: want A:B:STEP with B >= A and STEP > 0, got {text!r}")
            n = int(math.floor((b - a) / step + 1e-9)) + 1
            if n > 100000:
                raise UserError(f"{what}: {n} values is too many")
            vals = [a + i * step for i in range(n)]
        else:
            vals = [float(p) for p in text.split(",") if p.strip()]
    except ValueError:
        raise UserError(f"{what}: want A:B:STEP or a comma list of numbers, got {text!r}") from None
    if not vals or not all(math.isfinite(v) for v in vals):
        raise UserError(f"{what}: want finite numbers, got {text!r}")
    return sorted(set(round(v, 12) for v in vals))


@dataclass(frozen=True)
class Spread:
    """A model-file key drawn uniformly within +-``fraction`` of its value."""

    key: str
    fraction: float


def parse_spread(text: str) -> Spread:
    """One ``--spread KEY=PCT%`` (or ``KEY=FRACTION``) of ``aeroctl montecarlo``.

    Parameters
    ----------
    text : str
        ``KEY=PCT%`` or ``KEY=FRACTION``, e.g. ``pitch_inertia_kg_m2=10%``.

    Returns
    -------
    Spread
        The model-file key and its half-width as a fraction in [0, 1).
    """
    key, sep, val = text.partition("=")
    key, val = key.strip(), val.strip()
    if not sep or not key or not val:
        raise UserError(f"--spread: want KEY=PCT% or KEY=FRACTION, got {text!r}")
    try:
        f = float(val[:-1]) / 100.0 if val.endswith("%") else float(val)
    except ValueError:
        raise UserError(f"--spread {key}: not a number: {val!r}") from None
    if not (0.0 <= f < 1.0):
        raise UserError(f"--spread {key}: the spread must be in [0, 100) %, got {val}")
    return Spread(key, f)


_NUM_LINE = r"^(?P<key>{key})(?P<eq>\s*=\s*)(?P<val>[-+0-9.eE]+)(?P<rest>.*)$"


def model_value(text: str, key: str, model_path: str) -> float:
    """The numeric value of ``key = NUMBER`` in a model file's text (exactly one such line).

    Parameters
    ----------
    text : str
        The model file's text.
    key : str
        The key, e.g. ``pitch_inertia_kg_m2``.
    model_path : str
        The file, for the errors.

    Returns
    -------
    float
        The value; a :class:`UserError` when the key has no numeric line or more than one.
    """
    ms = list(re.finditer(_NUM_LINE.format(key=re.escape(key)), text, flags=re.M))
    if len(ms) != 1:
        raise UserError(
            f"--spread {key}: the model file {model_path} has {'no' if not ms else len(ms)} numeric line '{key} = ...'"
        )
    try:
        return float(ms[0]["val"])
    except ValueError:
        raise UserError(f"--spread {key}: {ms[0]['val']!r} in {model_path} is not a number") from None


def perturbed_model(text: str, values: dict[str, float]) -> str:
    """A model file's text with some keys' values replaced, everything else as it was.

    Parameters
    ----------
    text : str
        The model file's text.
    values : dict of str to float
        New value per key (each key's first ``key = NUMBER`` line is rewritten).

    Returns
    -------
    str
        The new text (comments and layout kept, so the file still reads like the original).
    """
    for key, v in values.items():
        text = re.sub(
            _NUM_LINE.format(key=re.escape(key)),
            lambda m: f"{m['key']}{m['eq']}{v!r}{m['rest']}",
            text,
            count=1,
            flags=re.M,
        )
    return text


def sweep_scenarios(
    base: Scenario, speeds: list[float], amplitudes_m: list[float], alphas_rad: list[float] = (0.0,)
) -> list[Scenario]:
    """The grid speed x plunge release (x pitch release), named ``U=.. h=.. a=..``.

    Parameters
    ----------
    base : Scenario
        What every run shares (model, gains, duration, cam, ...).
    speeds : list of float
        Airspeeds [m/s].
    amplitudes_m : list of float
        Plunge releases [m].
    alphas_rad : list of float
        Pitch releases [rad].

    Returns
    -------
    list of Scenario
        One per grid point, speeds outermost.
    """
    out = []
    for u in speeds:
        for h in amplitudes_m:
            for a in alphas_rad:
                out.append(
                    replace(
                        base,
                        name=f"U={u:g} h={h:g} a={a:g}",
                        speed_mps=float(u),
                        profile=[],
                        ic_h_m=float(h),
                        ic_alpha_rad=float(a),
                    )
                )
    return out


def montecarlo_scenarios(
    base: Scenario,
    n: int,
    speed_range: tuple[float, float],
    h_range: tuple[float, float],
    spreads: list[Spread],
    noise_range: tuple[float, float],
    seed: int,
    work_dir: Path,
) -> list[tuple[Scenario, dict]]:
    """``n`` random runs drawn around a base scenario.

    Speed and plunge release uniform in their ranges, every spread key uniform within its band
    (one perturbed model file per run under ``work_dir``), encoder noise uniform in
    ``noise_range`` counts, a seed per run; the same ``seed`` gives the same draws.

    Parameters
    ----------
    base : Scenario
        What every run shares.
    n : int
        Number of draws.
    speed_range, h_range, noise_range : (float, float)
        Uniform ranges of the airspeed [m/s], plunge release [m] and encoder noise [counts].
    spreads : list of Spread
        Model-file keys to draw.
    seed : int
        Seed of the draws.
    work_dir : Path
        Folder for the perturbed model files.

    Returns
    -------
    list of (Scenario, dict)
        Each run and the model values drawn for it (key -> value).
    """
    rng = np.random.default_rng(seed)
    text = Path(base.model).read_text()
    nominal = {s.key: model_value(text, s.key, base.model) for s in spreads}
    work_dir.mkdir(parents=True, exist_ok=True)
    out = []
    for i in range(n):
        u = float(rng.uniform(*speed_range))
        h = float(rng.uniform(*h_range))
        noise = float(rng.uniform(*noise_range))
        vals = {s.key: float(nominal[s.key] * rng.uniform(1 - s.fraction, 1 + s.fraction)) for s in spreads}
        model = base.model
        if spreads:
            model = str(work_dir / f"model-{i:05d}.toml")
            Path(model).write_text(perturbed_model(text, vals))
        sc = replace(
            base,
            name=f"mc{i:05d}",
            model=model,
            speed_mps=u,
            profile=[],
            ic_h_m=h,
            noise_counts=(noise, noise),
            seed=int(rng.integers(1, 2**31)),
        )
        out.append((sc, vals))
    return out


def _chunks(items: list, n_chunks: int) -> list[list]:
    n_chunks = max(1, min(n_chunks, len(items)))
    return [items[i::n_chunks] for i in range(n_chunks)]


def _run_chunk(indexed: list[tuple[int, Scenario]]) -> list[tuple[int, dict]]:
    res = run_batch([sc for _, sc in indexed])
    return [(i, r) for (i, _), r in zip(indexed, res)]


class _Progress:
    """A tqdm bar on stderr (a plain line every few seconds when stderr is not a terminal)."""

    def __init__(self, total: int, enabled: bool, desc: str):
        self.bar = None
        if enabled:
            from tqdm import tqdm

            self.bar = tqdm(
                total=total,
                desc=desc,
                unit="run",
                file=sys.stderr,
                mininterval=0.2 if sys.stderr.isatty() else 5.0,
                dynamic_ncols=True,
            )
        self.lock = threading.Lock()

    def update(self, n: int = 1):
        if self.bar is not None:
            with self.lock:
                self.bar.update(n)

    def close(self):
        if self.bar is not None:
            self.bar.close()


def run_campaign(
    scenarios: list[Scenario],
    workers: int | None = None,
    dask: str | None = None,
    progress: bool = True,
    desc: str = "runs",
    chunk_runs: int = 8,
) -> list[dict]:
    """Run every scenario; results in the order given.

    Parameters
    ----------
    scenarios : list of Scenario
        The runs.
    workers : int, optional
        Runner processes at once (default: every core, ``os.cpu_count()``).
    dask : str, optional
        ``"local"`` (a ``LocalCluster`` of ``workers`` processes) or a scheduler address
        (``tcp://host:8786``); None runs on this machine's threads.
    progress : bool
        Show a progress bar on stderr.
    desc : str
        The bar's label.
    chunk_runs : int
        Scenarios per runner process (a chunk); smaller chunks update the bar more often.

    Returns
    -------
    list of dict
        The runner's batch result of each scenario (verdict, settling time, maxima, trip).
    """
    import os

    if not scenarios:
        return []
    workers = workers or os.cpu_count() or 1
    if workers < 1:
        raise UserError(f"--workers must be >= 1, got {workers}")
    indexed = list(enumerate(scenarios))
    n_chunks = max(workers, math.ceil(len(indexed) / max(1, chunk_runs)))
    chunks = _chunks(indexed, n_chunks)
    results: list[dict | None] = [None] * len(scenarios)
    bar = _Progress(len(scenarios), progress, desc)
    try:
        if dask is None:
            with ThreadPoolExecutor(workers) as ex:
                futs = [ex.submit(_run_chunk, c) for c in chunks]
                for f in as_completed(futs):
                    _collect(f.result(), results, bar)
        else:
            _run_on_dask(chunks, results, bar, dask, workers)
    finally:
        bar.close()
    return results  # type: ignore[return-value]


def _collect(done: list[tuple[int, dict]], results: list, bar: _Progress) -> None:
    for i, r in done:
        results[i] = r
    bar.update(len(done))


def _run_on_dask(chunks, results, bar, address: str, workers: int) -> None:
    from distributed import Client, LocalCluster, as_completed as dask_completed

    cluster = None
    try:
        if address == "local":
            # The scheduler's HTTP server (health routes; no dashboard without bokeh) on a free
            # loopback port: with None it takes Dask's default 8787 and warns when another
            # cluster holds it.
            cluster = LocalCluster(
                n_workers=workers,
                threads_per_worker=1,
                processes=True,
                dashboard_address="127.0.0.1:0",
                host="127.0.0.1",
            )
            client = Client(cluster)
        else:
            try:
                client = Client(address, timeout=10)
            except (OSError, TimeoutError, ValueError) as exc:
                raise UserError(f"--dask {address}: cannot reach the scheduler: {exc}") from None
        with client:
            futs = client.map(_run_chunk, chunks, pure=False)
            for f in dask_completed(futs):
                _collect(f.result(), results, bar)
    finally:
        if cluster is not None:
            cluster.close()


def summary(results: list[dict]) -> dict:
    """Verdict counts, trip reasons and settling times of a campaign's results.

    Parameters
    ----------
    results : list of dict
        What :func:`run_campaign` returned.

    Returns
    -------
    dict
        ``runs``; ``verdicts`` (verdict -> count, those that occur); ``trip_reasons``
        (reason -> count); ``settling_time_s`` (median and max over the decayed runs, or None).
    """
    counts = {v: 0 for v in VERDICTS}
    for r in results:
        counts[r["verdict"]] = counts.get(r["verdict"], 0) + 1
    trips: dict[str, int] = {}
    for r in results:
        if r.get("tripped"):
            trips[r["tripped"]["reason"]] = trips.get(r["tripped"]["reason"], 0) + 1
    settle = [r["settling_time_s"] for r in results if r["verdict"] == "decayed" and r["settling_time_s"] is not None]
    return {
        "runs": len(results),
        "verdicts": {k: v for k, v in counts.items() if v},
        "trip_reasons": trips,
        "settling_time_s": ({"median": float(np.median(settle)), "max": float(np.max(settle))} if settle else None),
    }


def verdict_table(rows: list[tuple[float, float, str]]) -> str:
    """Text map: one line per plunge release, one column per airspeed, a letter per verdict.

    Parameters
    ----------
    rows : list of (float, float, str)
        Airspeed [m/s], plunge release [m] and verdict of each run.

    Returns
    -------
    str
        The table, highest release first, with a legend line; ``?`` where no run was made.
    """
    letters = {"decayed": ".", "decaying": "d", "lco": "L", "diverged": "X", "tripped": "T"}
    speeds = sorted({u for u, _, _ in rows})
    amps = sorted({h for _, h, _ in rows})
    cell = {(u, h): v for u, h, v in rows}
    head = "h [mm] \\ U [m/s] " + " ".join(f"{u:>5g}" for u in speeds)
    lines = [head]
    for h in reversed(amps):
        lines.append(f"{h * 1e3:>17.3g} " + " ".join(f"{letters.get(cell.get((u, h)), '?'):>5}" for u in speeds))
    lines.append("   " + ", ".join(f"{c} {v}" for v, c in letters.items()))
    return "\n".join(lines)


def plot_verdict_map(points: list[tuple[float, float, str]], path: Path, title: str, grid: bool) -> Path:
    """Verdicts over airspeed (x) and plunge release (y).

    Filled cells for a grid, markers for random draws; every verdict in its own colour and
    marker, named in the legend with its count.

    Parameters
    ----------
    points : list of (float, float, str)
        Airspeed [m/s], plunge release [m] and verdict of each run.
    path : Path
        The PNG to write (its folder is created).
    title : str
        Figure title.
    grid : bool
        The points are a grid (:func:`sweep_scenarios`): draw cells; else markers.

    Returns
    -------
    Path
        ``path``.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.patches import Patch

    fig, ax = plt.subplots(figsize=(8, 5), dpi=120)
    present = [v for v in VERDICTS if any(p[2] == v for p in points)]
    if grid:
        speeds = sorted({u for u, _, _ in points})
        amps = sorted({h for _, h, _ in points})
        du = min(np.diff(speeds)) if len(speeds) > 1 else 1.0
        dh = min(np.diff(amps)) if len(amps) > 1 else max(amps[0], 1e-3) * 0.5
        for u, h, v in points:
            ax.add_patch(
                plt.Rectangle(
                    (u - du / 2, (h - dh / 2) * 1e3),
                    du,
                    dh * 1e3,
                    facecolor=VERDICT_COLOURS[v],
                    edgecolor="white",
                    lw=0.5,
                )
            )
        ax.set_xlim(speeds[0] - du / 2, speeds[-1] + du / 2)
        ax.set_ylim((amps[0] - dh / 2) * 1e3, (amps[-1] + dh / 2) * 1e3)
        handles = [
            Patch(facecolor=VERDICT_COLOURS[v], label=f"{v} ({sum(p[2] == v for p in points)})") for v in present
        ]
    else:
        handles = []
        for v in present:
            us = [p[0] for p in points if p[2] == v]
            hs = [p[1] * 1e3 for p in points if p[2] == v]
            handles.append(
                ax.scatter(
                    us,
                    hs,
                    c=VERDICT_COLOURS[v],
                    marker=VERDICT_MARKERS[v],
                    s=28,
                    label=f"{v} ({len(us)})",
                    edgecolors="white",
                    linewidths=0.4,
                )
            )
    ax.set_xlabel("airspeed U [m/s]")
    ax.set_ylabel("plunge release h0 [mm]")
    ax.set_title(title, fontsize=10)
    ax.legend(handles=handles, loc="upper left", bbox_to_anchor=(1.01, 1.0), title="verdict", fontsize=9)
    ax.grid(True, alpha=0.3)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path)
    plt.close(fig)
    return path


def default_work_dir() -> tempfile.TemporaryDirectory:
    """A temporary folder for a campaign's perturbed model files (removed when it is cleaned up).

    Returns
    -------
    tempfile.TemporaryDirectory
        The folder; use it as a context manager.
    """
    return tempfile.TemporaryDirectory(prefix="aeroctl-campaign-")
