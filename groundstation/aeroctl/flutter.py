"""Open-loop flutter analysis: eigenvalue sweep over airspeed, branch tracking, flutter point.

The flutter speed is where the largest real part of the eigenvalues of A(U) crosses zero; it
is bracketed on the sweep grid and then found by Brent's method (``scipy.optimize.brentq``), so
it does not depend on the grid step. Branches are followed from one airspeed to the next by a
minimum-distance assignment of eigenvalues (``scipy.optimize.linear_sum_assignment``) and named
at the first airspeed by their mode shape (pitch, plunge, servo).
"""

from __future__ import annotations

import math
import sys
import time
from dataclasses import dataclass, field

import numpy as np
from scipy.optimize import brentq, linear_sum_assignment

from .errors import UserError
from .model import RigModel, state_space, zero_wind_frequencies_hz


@dataclass
class FlutterResult:
    """What a flutter sweep found. Frequencies in Hz, speeds in m/s, eigenvalues in 1/s."""

    speeds_mps: np.ndarray
    branches: dict[str, np.ndarray]  # name -> complex eigenvalue per speed (upper half-plane)
    branch_freq0_hz: dict[str, float]  # name -> |lambda|/2pi at the first speed
    flutter_speed_mps: float | None
    flutter_freq_hz: float | None
    unstable_branch: str | None
    crossings_mps: list[float] = field(default_factory=list)
    zero_wind_freqs_hz: list[float] = field(default_factory=list)
    n_states: int = 12

    def to_json(self) -> dict:
        """The stable ``--json`` keys."""
        return {
            "flutter_speed_mps": self.flutter_speed_mps,
            "flutter_freq_hz": self.flutter_freq_hz,
            "zero_wind_freqs_hz": self.zero_wind_freqs_hz,
            "unstable_branch": self.unstable_branch,
            "unstable_branch_freq0_hz": (
                self.branch_freq0_hz.get(self.unstable_branch) if self.unstable_branch else None
            ),
            "stability_crossings_mps": self.crossings_mps,
            "sweep_mps": [float(self.speeds_mps[0]), float(self.speeds_mps[-1]), len(self.speeds_mps)],
            "n_states": self.n_states,
        }


def max_real_part(rig: RigModel, U: float, n_states: int = 12) -> float:
    """Largest real part of the open-loop eigenvalues at airspeed U [1/s].

    Parameters
    ----------
    rig : RigModel
        The rig.
    U : float
        Airspeed [m/s].
    n_states : {12, 8}
        Realisation of :func:`aeroctl.model.state_space`.

    Returns
    -------
    float
        max Re(lambda) [1/s]: positive above the flutter speed.
    """
    A, *_ = state_space(rig, U, n_states)
    return float(np.max(np.linalg.eigvals(A).real))


def _name_modes(rig: RigModel, U: float, n_states: int):
    """Oscillatory eigenvalues (Im > 0) at U, named by their dominant coordinate."""
    A, *_ = state_space(rig, U, n_states)
    lam, vec = np.linalg.eig(A)
    names, vals = [], []
    scale = np.array([1.0, rig.b, rig.b])  # compare h [m] with b*alpha and b*beta [m]
    for k in np.argsort(np.abs(lam)):
        if lam[k].imag <= 1e-9:
            continue
        shape = np.abs(vec[:3, k]) * scale
        name = ("plunge", "pitch", "servo")[int(np.argmax(shape))]
        while name in names:
            name += "'"
        names.append(name)
        vals.append(lam[k])
    return names, np.array(vals)


def validate_sweep(umin: float, umax: float, step: float) -> None:
    """Refuse a sweep range that makes no sense, with a message naming the bad value.

    Parameters
    ----------
    umin, umax, step : float
        Airspeed range and step [m/s]: finite, ``0 <= umin < umax``, ``step > 0`` and at
        most 200000 points; anything else is a :class:`UserError`.
    """
    for label, v in (("--umin", umin), ("--umax", umax), ("--step", step)):
        if not math.isfinite(v):
            raise UserError(f"{label} must be a finite number, got {v}")
    if umin < 0:
        raise UserError(f"--umin must be >= 0 m/s, got {umin}")
    if umin >= umax:
        raise UserError(f"--umin ({umin}) must be below --umax ({umax})")
    if step <= 0:
        raise UserError(f"--step must be > 0 m/s, got {step}")
    if step > umax - umin:
        raise UserError(f"--step ({step} m/s) must not exceed the sweep range --umax - --umin ({umax - umin} m/s)")
    if (umax - umin) / step > 200_000:
        raise UserError(f"--step {step} gives more than 200000 sweep points; use a larger step")


def sweep(
    rig: RigModel, umin: float = 0.5, umax: float = 40.0, step: float = 0.1, n_states: int = 12, progress=None
) -> FlutterResult:
    """Eigenvalue sweep of A(U) over [umin, umax] and the first flutter crossing.

    Parameters
    ----------
    rig : RigModel
    umin, umax, step : float
        Airspeed range and grid step [m/s]; the flutter speed itself is refined by root
        finding, so the step only needs to be fine enough to bracket it.
    n_states : {12, 8}
    progress : callable(i, n, U) or None
        Called every few points, for a progress line.

    Returns
    -------
    FlutterResult
        The branches over the grid, the first crossing (flutter speed and frequency, or None
        when there is none in the range) and the zero-wind frequencies.
    """
    validate_sweep(umin, umax, step)
    n = int(math.floor((umax - umin) / step + 1e-9)) + 1
    speeds = umin + step * np.arange(n)
    if umax - speeds[-1] > 1e-9 * max(1.0, umax):
        speeds = np.append(speeds, umax)
    speeds = np.round(speeds, 12)
    names, prev = _name_modes(rig, float(speeds[0]), n_states)
    freq0 = {n: float(abs(v)) / (2 * math.pi) for n, v in zip(names, prev)}
    tracks = np.zeros((len(names), len(speeds)), dtype=complex)
    tracks[:, 0] = prev
    growth = np.zeros(len(speeds))
    A, *_ = state_space(rig, float(speeds[0]), n_states)
    growth[0] = np.max(np.linalg.eigvals(A).real)
    for i in range(1, len(speeds)):
        A, *_ = state_space(rig, float(speeds[i]), n_states)
        lam = np.linalg.eigvals(A)
        growth[i] = np.max(lam.real)
        upper = lam[lam.imag >= -1e-12]
        cost = np.abs(prev[:, None] - upper[None, :])
        rows, cols = linear_sum_assignment(cost)
        cur = prev.copy()
        cur[rows] = upper[cols]
        tracks[:, i] = cur
        prev = cur
        if progress and (i % 50 == 0 or i == len(speeds) - 1):
            progress(i + 1, len(speeds), float(speeds[i]))

    crossings = []
    for i in range(1, len(speeds)):
        if growth[i - 1] < 0 <= growth[i] or growth[i - 1] >= 0 > growth[i]:
            lo, hi = float(speeds[i - 1]), float(speeds[i])
            crossings.append(brentq(lambda u: max_real_part(rig, u, n_states), lo, hi, xtol=1e-10, rtol=1e-12))
    flutter_speed = flutter_freq = unstable = None
    first_up = next((u for u in crossings if max_real_part(rig, u + 1e-6, n_states) > 0), None)
    if first_up is not None:
        flutter_speed = float(first_up)
        A, *_ = state_space(rig, flutter_speed, n_states)
        lam = np.linalg.eigvals(A)
        crit = lam[np.argmax(lam.real + 1e-9 * (lam.imag > 0))]
        flutter_freq = float(abs(crit.imag)) / (2 * math.pi)
        # The branch whose tracked eigenvalue near the flutter speed is the critical one.
        j = int(np.argmin(np.abs(speeds - flutter_speed)))
        unstable = names[int(np.argmin(np.abs(tracks[:, j] - complex(crit.real, abs(crit.imag)))))]
    return FlutterResult(
        speeds_mps=speeds,
        branches={n: tracks[k] for k, n in enumerate(names)},
        branch_freq0_hz=freq0,
        flutter_speed_mps=flutter_speed,
        flutter_freq_hz=flutter_freq,
        unstable_branch=unstable,
        crossings_mps=[float(c) for c in crossings],
        zero_wind_freqs_hz=zero_wind_frequencies_hz(rig),
        n_states=n_states,
    )


def progress_printer(label: str):
    """A progress callback that redraws one line on a terminal's stderr (silent otherwise).

    Parameters
    ----------
    label : str
        Printed before the count.

    Returns
    -------
    callable(i, n, U) or None
        The callback for :func:`sweep`'s ``progress``; None when stderr is no terminal.
    """
    if not sys.stderr.isatty():
        return None
    t0 = time.monotonic()

    def show(i: int, n: int, U: float) -> None:
        sys.stderr.write(f"\r{label}: {i}/{n} points, U = {U:6.2f} m/s, {time.monotonic() - t0:5.1f} s")
        if i == n:
            sys.stderr.write("\n")
        sys.stderr.flush()

    return show


def plot_root_locus(res: FlutterResult, path, title: str = "") -> None:
    """Root locus (real vs imaginary part, coloured by airspeed) and frequency/growth vs U.

    Like Fig. 3 of Block & Gilliatt: the pitch branch crossing into the right half-plane marks
    flutter. The servo branch (near -25 +/- 43j 1/s) lies far off the aeroelastic roots and is
    drawn only in the right-hand panels.

    Parameters
    ----------
    res : FlutterResult
        What :func:`sweep` found.
    path : str or Path
        The PNG to write.
    title : str
        Figure title.
    """
    from .plots import locus_figure

    plt, fig, ax, axf, axg = locus_figure()
    U = res.speeds_mps
    sc = None
    for name, lam in res.branches.items():
        f0 = res.branch_freq0_hz[name]
        if not name.startswith("servo"):
            sc = ax.scatter(lam.real, lam.imag, c=U, cmap="viridis", s=8, vmin=U[0], vmax=U[-1])
            ax.annotate(
                f"{name} ({f0:.2f} Hz)",
                (lam.real[0], lam.imag[0]),
                textcoords="offset points",
                xytext=(6, 6),
                fontsize=9,
            )
        axf.plot(U, np.abs(lam.imag) / (2 * np.pi), label=name)
        axg.plot(U, lam.real, label=name)
    ax.axvline(0, color="k", lw=0.8)
    if res.flutter_speed_mps is not None:
        wf = 2 * np.pi * res.flutter_freq_hz
        ax.plot([0], [wf], "r*", ms=14, label=f"flutter {res.flutter_speed_mps:.2f} m/s, {res.flutter_freq_hz:.3f} Hz")
        ax.legend(loc="lower left")
        for a in (axf, axg):
            a.axvline(res.flutter_speed_mps, color="r", ls="--", lw=0.8)
    ax.set_xlabel("real part [1/s]")
    ax.set_ylabel("imaginary part [rad/s]")
    ax.set_title("open-loop root locus, upper half-plane" + (f" — {title}" if title else ""))
    ax.grid(alpha=0.3)
    if sc is not None:
        fig.colorbar(sc, ax=ax, label="airspeed U [m/s]")
    axf.set_ylabel("frequency [Hz]")
    axf.legend(fontsize=8)
    axf.grid(alpha=0.3)
    aero = [lam.real for n, lam in res.branches.items() if not n.startswith("servo")]
    if aero:
        lo, hi = float(np.min(aero)), float(np.max(aero))
        pad = 0.1 * (hi - lo + 1e-9)
        axg.set_ylim(lo - pad, hi + pad)
        axg.set_title("servo branch off-scale" if len(aero) < len(res.branches) else "", fontsize=8)
    axg.axhline(0, color="k", lw=0.8)
    axg.set_ylabel("real part [1/s]")
    axg.set_xlabel("airspeed U [m/s]")
    axg.grid(alpha=0.3)
    fig.savefig(path, dpi=110)
    plt.close(fig)
