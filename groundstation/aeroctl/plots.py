"""Figures of recorded runs, laid out like Block & Gilliatt's: response histories and estimates.

- :func:`plot_responses`: plunge, pitch and flap against time for one or more runs (e.g.
  uncontrolled vs controlled at 16 m/s, the paper's Figs. 6-9).
- :func:`plot_estimates`: the observer's estimate against the plant's true state (h, alpha and
  their rates), the check that the Kalman observer tracks the rig.
"""

from __future__ import annotations

import math

import numpy as np

from .runfile import Run

_STYLE = {"uncontrolled": dict(color="tab:red", lw=1.0), "controlled": dict(color="tab:blue", lw=1.2)}


def _plt():
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    return plt


def plot_responses(runs: dict[str, Run], path, title: str = "") -> None:
    """Plunge [mm], pitch [deg] and flap [deg] histories of each run, one colour per run.

    Parameters
    ----------
    runs : dict of str to Run
        Legend label to run.
    path : str or Path
        The PNG to write.
    title : str
        Figure title.
    """
    plt = _plt()
    fig, axes = plt.subplots(3, 1, figsize=(10, 8), sharex=True, layout="constrained")
    for label, run in runs.items():
        st = _STYLE.get(label.split()[0], dict(lw=1.0))
        t = run["t_s"]
        axes[0].plot(t, 1e3 * run["h_m"], label=label, **st)
        axes[1].plot(t, np.degrees(run["alpha_rad"]), label=label, **st)
        if run.has("flap_applied_rad"):
            axes[2].plot(t, np.degrees(run["flap_applied_rad"]), label=label, **st)
    axes[0].set_ylabel("plunge h [mm]\n(positive down)")
    axes[1].set_ylabel("pitch α [deg]\n(nose up)")
    axes[2].set_ylabel("flap β [deg]\n(trailing edge down)")
    axes[2].set_xlabel("time [s]")
    for ax in axes:
        ax.grid(alpha=0.3)
        ax.axhline(0, color="k", lw=0.5)
    axes[0].legend(loc="upper right")
    axes[0].set_title(title or "response")
    fig.savefig(path, dpi=110)
    plt.close(fig)


def plot_estimates(run: Run, path, title: str = "") -> None:
    """Observer estimate vs the plant's true state for h, alpha, h', alpha'.

    Parameters
    ----------
    run : Run
        A controlled run with the estimate columns.
    path : str or Path
        The PNG to write.
    title : str
        Figure title.
    """
    plt = _plt()
    rows = [("h_m", "xhat_0", 1e3, "h [mm]"), ("alpha_rad", "xhat_1", 180 / math.pi, "α [deg]"),
            ("h_dot_m_s", "xhat_3", 1e3, "h' [mm/s]"), ("alpha_dot_rad_s", "xhat_4", 180 / math.pi, "α' [deg/s]")]
    fig, axes = plt.subplots(len(rows), 1, figsize=(10, 9), sharex=True, layout="constrained")
    t = run["t_s"]
    for ax, (true, est, k, label) in zip(axes, rows):
        if run.has(true):
            ax.plot(t, k * run[true], color="k", lw=1.6, label="true (plant)")
        if run.has(est):
            ax.plot(t, k * run[est], color="tab:orange", lw=1.0, ls="--", label="estimated (observer)")
        ax.set_ylabel(label)
        ax.grid(alpha=0.3)
    axes[0].legend(loc="upper right")
    axes[-1].set_xlabel("time [s]")
    axes[0].set_title(title or "Kalman observer: estimated vs true states")
    fig.savefig(path, dpi=110)
    plt.close(fig)
