"""Figures of recorded runs, laid out like Block & Gilliatt's: response histories and estimates.

- :func:`plot_responses`: plunge, pitch and flap against time for one or more runs (e.g.
  uncontrolled vs controlled at 16 m/s, the paper's Figs. 6-9).
- :func:`plot_estimates`: the observer's estimate against the plant's true state (h, alpha and
  their rates), the check that the Kalman observer tracks the rig.
- :func:`plot_experiment`: one experiment (A, B or C) like the paper's Figs. 15-18: plunge and
  pitch measured and estimated, the flap, the moment control starts marked and the hand's
  pushes and kicks shaded.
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


def locus_figure():
    """An empty root-locus figure: the locus on the left, two panels on the right that share
    their airspeed axis (the layout of Block & Gilliatt's Figs. 3 and 4).

    Returns
    -------
    plt : module
        ``matplotlib.pyplot`` on the Agg backend (to close the figure once it is saved).
    fig : matplotlib.figure.Figure
        The figure, 12 x 5.5 in, constrained layout.
    ax : matplotlib.axes.Axes
        The locus panel (left, full height).
    ax_top, ax_bottom : matplotlib.axes.Axes
        The right-hand panels, top and bottom; the bottom one shares the top one's x axis.
    """
    plt = _plt()
    fig = plt.figure(figsize=(12, 5.5), layout="constrained")
    grid = fig.add_gridspec(2, 2, width_ratios=[1.3, 1])
    ax = fig.add_subplot(grid[:, 0])
    ax_top = fig.add_subplot(grid[0, 1])
    return plt, fig, ax, ax_top, fig.add_subplot(grid[1, 1], sharex=ax_top)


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
    rows = [
        ("h_m", "xhat_0", 1e3, "h [mm]"),
        ("alpha_rad", "xhat_1", 180 / math.pi, "α [deg]"),
        ("h_dot_m_s", "xhat_3", 1e3, "h' [mm/s]"),
        ("alpha_dot_rad_s", "xhat_4", 180 / math.pi, "α' [deg/s]"),
    ]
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


def control_start_s(run: Run) -> float | None:
    """The time of the first armed sample (control switched on).

    Parameters
    ----------
    run : Run
        A run with ``t_s`` and ``safety_state`` columns.

    Returns
    -------
    float or None
        Seconds from the release, None when the run was never armed.
    """
    st = np.asarray(run["safety_state"])
    armed = np.flatnonzero(st == 1)
    return float(run["t_s"][armed[0]]) if armed.size else None


def plot_experiment(run: Run, path, title: str = "", disturbances=()) -> None:
    """Plunge and pitch (measured by the encoders, estimated by the observer), flap (commanded
    and applied) of one run, with a vertical line where control starts (the paper's Figs. 15-18).

    Parameters
    ----------
    run : Run
        The run (``y_h_m``, ``y_alpha_rad``, ``xhat_0``, ``xhat_1``, flap and state columns).
    path : str or Path
        The PNG to write.
    title : str
        Figure title.
    disturbances : sequence of (str, float, float)
        Label, start and end [s] of each push or kick, shaded.
    """
    plt = _plt()
    fig, axes = plt.subplots(3, 1, figsize=(10, 8), sharex=True, layout="constrained")
    t = run["t_s"]
    rows = [
        ("y_h_m", "xhat_0", 1e3, "plunge h [mm]\n(positive down)"),
        ("y_alpha_rad", "xhat_1", 180 / math.pi, "pitch α [deg]\n(nose up)"),
    ]
    for ax, (meas, est, k, label) in zip(axes, rows):
        ax.plot(t, k * run[meas], color="k", lw=1.4, label="measured (encoder)")
        armed = np.asarray(run["safety_state"]) == 1
        e = np.where(armed | (np.asarray(run["safety_state"]) == 0), k * run[est], np.nan)
        ax.plot(t, e, color="tab:orange", lw=1.0, ls="--", label="estimated (observer)")
        ax.set_ylabel(label)
    axes[2].plot(t, np.degrees(run["flap_cmd_rad"]), color="tab:green", lw=0.8, label="commanded")
    axes[2].plot(t, np.degrees(run["flap_applied_rad"]), color="tab:blue", lw=1.2, label="applied (servo)")
    axes[2].set_ylabel("flap β [deg]\n(trailing edge down)")
    axes[2].set_xlabel("time [s]")
    t_on = control_start_s(run)
    for ax in axes:
        ax.grid(alpha=0.3)
        ax.axhline(0, color="k", lw=0.5)
        for i, (lab, t0, t1) in enumerate(disturbances):
            ax.axvspan(t0, max(t1, t0 + 0.02), color="tab:purple", alpha=0.15, label=lab if ax is axes[0] else None)
        if t_on is not None:
            ax.axvline(t_on, color="tab:red", lw=1.5, label=f"control on ({t_on:.2f} s)" if ax is axes[0] else None)
    axes[0].legend(loc="upper right", fontsize=8)
    axes[2].legend(loc="upper right", fontsize=8)
    axes[0].set_title(title or "experiment")
    fig.savefig(path, dpi=110)
    plt.close(fig)
