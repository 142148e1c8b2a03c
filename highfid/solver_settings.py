"""The integrator's settings of a run (``SolverSettings``): its steps, Newton and
local-error tolerances, the factor on the smoothing scales and the formulation of the
CTQ runs. ``highfid.simulate`` (and ``highfid``) name it.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np

from . import layout as L
from .formulation import DEFAULT as DEFAULT_FORMULATION, REFERENCE, Formulation
from .formulation import formulation as get_formulation
from .pack import pack
from .params import Params
from .smooth import SMOOTHING


@dataclass(frozen=True)
class SolverSettings:
    """Integrator settings (SI).

    dt is the largest step: 5e-5 s, where MODEL.md 7 finds Newton still converging at
    the port openings; the local-error control (``lte_*``) shortens it through fast
    events (port transitions under pressure, cavitation, valve openings).
    ``step_angle`` > 0 also caps a step at the time the faster shaft takes to turn
    through that angle (the valve-plate timing). It is off: with 0.46 deg (5e-5 s at
    1525 rpm) and a 2e-4 s cap, low-speed designs took up to 2.2x longer steps (about
    10 % less CPU per design) and 3 of 33 designs of the default space moved by more
    than their repeatability (neutral pressure 0.25 psi at 700 rpm and 0.09 psi at
    1228 rpm, ripple 0.026 % at 831 rpm): the transitions' compressibility, not only
    the angle, sets the step the CTQs need. At 1525 rpm doubling the step of the
    neutral window moves its pressure by 0.05 psi, quadrupling by 0.35 psi (the chamber
    transitions set the mean swivel moment: a step that lags
    them shifts the swash's equilibrium and the creep speed). Newton
    tolerances are ``atol_*`` / ``rtol`` (``integrator.integrate``). ``smoothing``
    multiplies every numerical smoothing scale of the model (``smooth.SMOOTHING``): a
    well-posed CTQ does not move when it is halved or doubled (MODEL.md 6).

    ``lte_pressure_chamber`` (0.3 bar) resolves the chamber pressures through the port
    transitions well enough for the torque ripple, a peak-to-peak: halving the step and
    every tolerance moves the nominal ripple by 0.3 % (0.1 % at 0.1 bar, which costs a
    fifth more steps of a loaded run; 0.5 bar, the earlier value, 0.45 %).

    Attributes
    ----------
    dt, dt_min : float
        Largest and smallest step [s].
    step_angle : float
        Shaft angle per step [rad], 0: off.
    max_iter : int
        Newton iterations per step at most.
    rtol : float
        Relative Newton tolerance.
    atol_pressure, atol_position, atol_velocity, atol_speed, atol_angle : float
        Absolute Newton tolerances [Pa, m, m/s, rad/s, rad].
    lte_rtol : float
        Relative local-error tolerance.
    lte_pressure_line, lte_pressure_chamber, lte_position, lte_velocity, lte_speed : float
        Absolute local-error tolerances [Pa, Pa, m, m/s, rad/s].
    smoothing : float
        Factor on every smoothing scale.
    formulation : str
        The formulation of the CTQ runs (``highfid.formulation``).

    Raises
    ------
    ValueError
        A value out of range, an unknown formulation, ``dt_min`` above ``dt``.
    TypeError
        A value that is not a number.
    """

    dt: float = 5e-5
    dt_min: float = 1e-9
    step_angle: float = 0.0
    max_iter: int = 30
    rtol: float = 1e-5
    atol_pressure: float = 500.0
    atol_position: float = 1e-8
    atol_velocity: float = 1e-6
    atol_speed: float = 1e-4
    atol_angle: float = 1e-9
    lte_rtol: float = 3e-4
    lte_pressure_line: float = 5e3
    lte_pressure_chamber: float = 3e4
    lte_position: float = 1e-6
    lte_velocity: float = 1e-3
    lte_speed: float = 1e-2
    smoothing: float = 1.0
    formulation: str = DEFAULT_FORMULATION
    """Phase lengths of the CTQ runs and the neutral step (``formulation``)."""

    def __post_init__(self):
        for name, value in self.__dict__.items():
            if name == "formulation":
                get_formulation(value)                  # ValueError naming the choices
                continue
            if name == "max_iter":
                if not (isinstance(value, int) and 1 <= value <= 1000):
                    raise ValueError(f"SolverSettings.max_iter = {value!r} is out of range: "
                                     "an integer in [1, 1000]")
                continue
            if not isinstance(value, (int, float)) or isinstance(value, bool):
                raise TypeError(f"SolverSettings.{name} = {value!r} is not a number")
            low_ok = value >= 0.0 if name == "step_angle" else value > 0.0
            if not (math.isfinite(value) and low_ok):
                raise ValueError(f"SolverSettings.{name} = {value!r} is out of range: a finite "
                                 f"number {'>= 0' if name == 'step_angle' else '> 0'}")
        if self.dt_min > self.dt:
            raise ValueError(f"SolverSettings.dt_min = {self.dt_min:g} s exceeds dt = "
                             f"{self.dt:g} s")

    def phases(self) -> Formulation:
        """The ``Formulation`` these settings name.

        Returns
        -------
        Formulation
            The formulation.
        """
        return get_formulation(self.formulation)

    def neutral(self) -> "SolverSettings":
        """The settings of a neutral phase: the largest step times the formulation's
        ``neutral_dt_factor``.

        Returns
        -------
        SolverSettings
            These settings with ``dt`` times ``neutral_dt_factor`` (themselves where it is 1).
        """
        f = self.phases().neutral_dt_factor
        return self if f == 1.0 else replace(self, dt=self.dt * f)

    def packed(self, prm: Params) -> np.ndarray:
        """``prm`` packed for the kernels with this run's smoothing scales.

        Parameters
        ----------
        prm : Params
            The design.

        Returns
        -------
        numpy.ndarray
            The packed parameters (``pack.pack``).
        """
        return pack(prm, SMOOTHING.scaled(self.smoothing))

    def lte_atol(self) -> np.ndarray:
        """Per-state absolute local-error tolerances (SI).

        Returns
        -------
        numpy.ndarray
            One tolerance per state (``layout``), in its SI unit.
        """
        a = np.full(L.N_STATE, self.lte_pressure_line)
        a[:L.N_CH] = self.lte_pressure_chamber
        a[L.X] = self.lte_position
        a[L.V] = self.lte_velocity
        a[L.WM] = a[L.WR] = self.lte_speed
        a[L.ZM] = a[L.THM] = a[L.THP] = self.lte_position
        return a

    def atol(self) -> np.ndarray:
        """Per-state absolute Newton tolerances (SI).

        Returns
        -------
        numpy.ndarray
            One tolerance per state (``layout``), in its SI unit.
        """
        a = np.full(L.N_STATE, self.atol_pressure)
        a[L.X] = self.atol_position
        a[L.V] = self.atol_velocity
        a[L.WM] = self.atol_speed
        a[L.WR] = self.atol_speed
        a[L.ZM] = self.atol_angle
        a[L.THM] = self.atol_angle
        a[L.THP] = self.atol_angle
        return a

    def to_dict(self) -> dict:
        """The settings as a dict of their fields (what a manifest pins).

        Returns
        -------
        dict
            Field name -> value.
        """
        return dict(self.__dict__)

    @classmethod
    def from_dict(cls, pinned: dict) -> "SolverSettings":
        """The settings a data set's manifest pinned (``to_dict``). A manifest written
        before the ``formulation`` field existed was labelled by the reference
        formulation, and keeps it.

        Parameters
        ----------
        pinned : dict
            The fields (``to_dict``).

        Returns
        -------
        SolverSettings
            The settings.
        """
        return cls(**{"formulation": REFERENCE.name, **pinned})
