"""Time profiles of the four inputs of a test-bench sequence.

A ``Profile`` is piecewise linear through its breakpoints and holds its end values
outside them, so any sequence of a test bench (steps as short ramps, holds, ramps) can
be written down. ``Inputs`` bundles the forward and reverse solenoid currents [A], the
motor load torque [N m] (positive opposes positive motor speed)
and the pump speed [rpm].
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .params import RPM


@dataclass(frozen=True)
class Profile:
    """Piecewise-linear signal through ``(times[i], values[i])``; constant outside.

    Parameters
    ----------
    times : sequence of float
        Times [s], not decreasing.
    values : sequence of float
        The values there (the signal's unit).

    Raises
    ------
    ValueError
        Unequal or empty sequences, a value that is not finite, decreasing times.
    """

    times: tuple
    values: tuple

    def __post_init__(self):
        t = np.asarray(self.times, float)
        v = np.asarray(self.values, float)
        if t.ndim != 1 or t.shape != v.shape or t.size == 0:
            raise ValueError("Profile needs equally long, non-empty times and values")
        if not (np.all(np.isfinite(t)) and np.all(np.isfinite(v))):
            raise ValueError("Profile times and values must be finite")
        if np.any(np.diff(t) < 0):
            raise ValueError(f"Profile times must not decrease: {list(t)}")
        object.__setattr__(self, "times", tuple(t))
        object.__setattr__(self, "values", tuple(v))

    @classmethod
    def constant(cls, value: float) -> "Profile":
        """A constant signal.

        Parameters
        ----------
        value : float
            Its value.

        Returns
        -------
        Profile
            The profile.
        """
        return cls((0.0,), (value,))

    @classmethod
    def points(cls, *tv) -> "Profile":
        """Profile.points((t0, v0), (t1, v1), ...).

        Parameters
        ----------
        *tv : tuple of float
            (time [s], value) pairs.

        Returns
        -------
        Profile
            The profile.
        """
        return cls(tuple(p[0] for p in tv), tuple(p[1] for p in tv))

    def __call__(self, t):
        return np.interp(t, self.times, self.values)


@dataclass(frozen=True)
class Inputs:
    """The four input profiles of a run.

    forward_current, reverse_current: solenoid currents [A] of the swash control.
    load_torque: torque [N m] that the load applies to the motor shaft against
        positive motor speed (a scenario gives it the sign of the motion it brakes).
    pump_speed_rpm: pump (and charge pump) shaft speed [rpm].
    dyno_gain: gain [N m s/rad] of the test-bench dynamometer, which adds the torque
        dyno_gain * (omega_m - omega_ref) with a reference that slowly follows the motor
        speed (``circuit.DYNO_WASHOUT_S``): it damps transients, not the mean load.

    Attributes
    ----------
    forward_current, reverse_current : Profile
        Solenoid currents [A].
    load_torque : Profile
        Load torque on the motor shaft [N m].
    pump_speed_rpm : Profile
        Pump shaft speed [rpm].
    dyno_gain : Profile
        Dynamometer gain [N m s/rad].
    """

    forward_current: Profile = field(default_factory=lambda: Profile.constant(0.0))
    reverse_current: Profile = field(default_factory=lambda: Profile.constant(0.0))
    load_torque: Profile = field(default_factory=lambda: Profile.constant(0.0))
    pump_speed_rpm: Profile = field(default_factory=lambda: Profile.constant(1525.0))
    dyno_gain: Profile = field(default_factory=lambda: Profile.constant(0.0))

    def table(self) -> np.ndarray:
        """Rows: times, forward and reverse current [A], load torque [N m], pump speed
        [rad/s], dyno gain [N m s/rad] (``circuit.U_*`` order).

        Returns
        -------
        numpy.ndarray
            The table, shape (6, number of breakpoints), SI (the pump speed in rad/s).

        Examples
        --------
        The pump speed goes in as rpm and comes out in rad/s: 1525 rpm is
        1525 / 60 = 25.417 rev/s, times 2 pi = 159.698 rad/s:

        >>> round(float(Inputs(pump_speed_rpm=Profile.constant(1525.0)).table()[4, 0]), 3)
        159.698
        """
        profs = (self.forward_current, self.reverse_current, self.load_torque,
                 self.pump_speed_rpm, self.dyno_gain)
        t = np.unique(np.concatenate([np.asarray(p.times) for p in profs]))
        if t.size == 1:
            t = np.array([t[0], t[0] + 1.0])
        rows = [t] + [p(t) for p in profs]
        rows[4] = rows[4] * RPM
        return np.ascontiguousarray(np.vstack(rows))
