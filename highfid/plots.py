"""Figures of the scenarios, drawn like the paper's (matplotlib, no screen needed)."""
from __future__ import annotations

import numpy as np
import pandas as pd

from .published import circuit_parameter
from .specs import PSI

NEUTRAL_LIMIT_PSI = circuit_parameter("neutral_pressure_limit", "psi")
"""Neutral pressure limit [psi] (paper section 1, ``data/circuit_parameters.csv``)."""


def _plt():
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    return plt


def _side_pressures(ax, t, sig: pd.DataFrame) -> None:
    """Both side pressures [bar g] over time, legend upper right."""
    ax.plot(t, sig["p1_bar"], label="side 1", lw=0.8)
    ax.plot(t, sig["p2_bar"], label="side 2", lw=0.8)
    ax.set_ylabel("pressure [bar g]")
    ax.legend(loc="upper right")


def _motor_torque(ax, t, sig: pd.DataFrame) -> None:
    """Motor torque [N m] over time."""
    ax.plot(t, sig["motor_torque_nm"], color="tab:red", lw=0.8)
    ax.set_ylabel("motor torque [N m]")


def _side_pressures_below(plt, fig, ax, t, sig: pd.DataFrame, title: str, path: str) -> None:
    """The last panel: the side pressures with the time axis; then the figure is saved."""
    _side_pressures(ax[-1], t, sig)
    ax[-1].set_xlabel("time [s]")
    _finish(plt, fig, ax, title, path)


def _finish(plt, fig, ax, title: str, path: str) -> None:
    """Grid every panel, title the first, save at 110 dpi and close."""
    for a in ax:
        a.grid(alpha=0.3)
    ax[0].set_title(title)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def plot_validation(sig: pd.DataFrame, path: str, title: str = "validation run") -> None:
    """Motor speed and torque (paper fig 13) and both side pressures (fig 14).

    Parameters
    ----------
    sig : pandas.DataFrame
        The run's signals.
    path : str
        The PNG written.
    title : str
        The figure's title.
    """
    plt = _plt()
    fig, ax = plt.subplots(3, 1, figsize=(9, 8), sharex=True)
    t = sig.index.values
    ax[0].plot(t, sig["omega_m_rpm"], color="tab:blue")
    ax[0].set_ylabel("motor speed [rpm]")
    _motor_torque(ax[1], t, sig)
    _side_pressures_below(plt, fig, ax, t, sig, title, path)


def plot_neutral(sig: pd.DataFrame, path: str, window: tuple, value_psi: float,
                 title: str) -> None:
    """Side pressures and their difference against the 30 psi limit (paper figs 18-19).

    Parameters
    ----------
    sig : pandas.DataFrame
        The run's signals.
    path : str
        The PNG written.
    window : tuple of float
        The neutral window [s].
    value_psi : float
        The neutral pressure [psi].
    title : str
        The figure's title.
    """
    plt = _plt()
    fig, ax = plt.subplots(2, 1, figsize=(9, 6.5), sharex=True)
    t = sig.index.values
    _side_pressures(ax[0], t, sig)
    dp_psi = (sig["p1_bar"] - sig["p2_bar"]).abs() * 1e5 / PSI
    ax[1].plot(t, dp_psi, lw=0.6, color="tab:gray", label="|p1 - p2|")
    ax[1].axhline(NEUTRAL_LIMIT_PSI, color="tab:red", ls="--", label="30 psi limit")
    ax[1].axvspan(window[0], window[1], color="tab:green", alpha=0.15, label="CTQ window")
    ax[1].axhline(value_psi, color="tab:green", lw=1.5,
                  label=f"neutral pressure {value_psi:.1f} psi")
    ax[1].set_ylim(0, max(4 * NEUTRAL_LIMIT_PSI, 1.5 * value_psi))
    ax[1].set_ylabel("|p1 - p2| [psi]")
    ax[1].set_xlabel("time [s]")
    ax[1].legend(loc="upper right", fontsize=8)
    _finish(plt, fig, ax, title, path)


def plot_start(sig: pd.DataFrame, path: str, peak_nm: float, title: str) -> None:
    """Motor torque and side pressures of the start from rest (paper fig 16).

    Parameters
    ----------
    sig : pandas.DataFrame
        The run's signals.
    path : str
        The PNG written.
    peak_nm : float
        The starting torque [N m].
    title : str
        The figure's title.
    """
    plt = _plt()
    fig, ax = plt.subplots(2, 1, figsize=(9, 6), sharex=True)
    t = sig.index.values
    _motor_torque(ax[0], t, sig)
    ax[0].axhline(peak_nm, color="k", ls=":", label=f"starting torque {peak_nm:.0f} N m")
    ax[0].legend(loc="lower right")
    _side_pressures_below(plt, fig, ax, t, sig, title, path)


def plot_ripple(sig: pd.DataFrame, path: str, window: tuple, ripple_pct: float,
                title: str) -> None:
    """Motor torque over two motor revolutions and its spectrum in shaft orders (fig 17).

    Parameters
    ----------
    sig : pandas.DataFrame
        The run's signals.
    path : str
        The PNG written.
    window : tuple of float
        The ripple window [s].
    ripple_pct : float
        The torque ripple [%].
    title : str
        The figure's title.
    """
    plt = _plt()
    t = sig.index.values
    th = sig["theta_m_rad"].values
    t_end = window[1]
    th_end = np.interp(t_end, t, th)
    two = np.abs(th - th_end) <= 4 * np.pi
    seg = two & (t <= t_end)
    tq = sig["motor_torque_nm"].values
    fig, ax = plt.subplots(2, 1, figsize=(9, 6.5))
    rev = (th[seg] - th[seg][0]) / (2 * np.pi)
    ax[0].plot(np.abs(rev), tq[seg], lw=0.8)
    ax[0].set_xlabel("motor revolutions")
    ax[0].set_ylabel("motor torque [N m]")
    ax[0].set_title(f"{title}: ripple {ripple_pct:.2f} %")
    w = (t >= window[0]) & (t <= window[1])
    x = tq[w] - tq[w].mean()
    spec = np.abs(np.fft.rfft(x * np.hanning(x.size))) * 2 / x.size
    f = np.fft.rfftfreq(x.size, d=float(np.median(np.diff(t[w]))))
    rev_hz = abs(np.mean(sig["omega_m_rpm"].values[w])) / 60.0
    ax[1].plot(f / rev_hz, spec, lw=0.8)
    ax[1].set_xlim(0, 40)
    for order in (9, 18, 27, 36):
        ax[1].axvline(order, color="tab:gray", ls=":", lw=0.8)
    ax[1].set_xlabel("order of motor speed")
    ax[1].set_ylabel("amplitude [N m]")
    for a in ax:
        a.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def plot_scenario(sig: pd.DataFrame, path: str, scenario, summary: dict) -> None:
    """The figure of one scenario run (``hst sim --plot``): the neutral window and its
    pressure for a to-neutral run, the torque peak for the start, the ripple for the
    ripple run, the validation figure otherwise.

    Parameters
    ----------
    sig : pandas.DataFrame
        The run's signals (``Result.signals``).
    path : str
        The PNG written.
    scenario : Scenario
        The scenario run: its ``name``, ``description`` and windows (``meta``).
    summary : dict
        The run's summary (``ctq.scenario_run``): ``neutral_pressure_psi`` [psi],
        ``starting_torque_nm`` [N m] or ``torque_ripple_pct`` [%], as the scenario has.
    """
    title = f"{scenario.name} ({scenario.description})"
    if scenario.name in ("forward_to_neutral", "reverse_to_neutral"):
        plot_neutral(sig, path, scenario.meta["neutral_window"],
                     summary["neutral_pressure_psi"], title)
    elif scenario.name == "start":
        plot_start(sig, path, summary["starting_torque_nm"], title)
    elif scenario.name == "ripple":
        plot_ripple(sig, path, scenario.meta["ripple_window"], summary["torque_ripple_pct"],
                    title)
    else:
        plot_validation(sig, path, title)
