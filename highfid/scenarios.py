"""Scenarios of MODEL.md section 4, written in terms of ``Params`` fields.

A scenario is a declarative object: input profiles (``profiles.Inputs``), a duration,
an output grid, and the initial motor speed. Factories build each from a ``Params``
(its operating point: ``pump_speed_rpm``, ``load_pressure_psi``, ``stroke_current``).
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from .params import PSI, Params
from .profiles import Inputs, Profile


@dataclass(frozen=True)
class Scenario:
    """A test-bench sequence: what is applied, for how long, and what is recorded."""

    name: str
    inputs: Inputs
    t_end: float
    output_dt: float = 1e-3
    initial_motor_speed_rpm: float = 0.0
    initial_stroke: float = 0.0
    """Initial swash angle as a signed fraction of the maximum angle."""
    initial_side_dp: float = 0.0
    """Initial p1 - p2 [Pa] (the high side starts this far above charge pressure)."""
    description: str = ""
    meta: dict = field(default_factory=dict)

    def output_times(self) -> np.ndarray:
        n = int(round(self.t_end / self.output_dt))
        return np.linspace(0.0, n * self.output_dt, n + 1)


VALIDATION_PUMP_SPEED_RPM = 3100.0
"""Pump speed of the validation run: the 49 cc motor reaches about 3000 rpm on the
49 cc pump at full stroke (paper section 3: "around 3000 rpm in one direction")."""


def load_torque_for_pressure(prm: Params, dp: float) -> float:
    """Motor torque [N m] that holds a loop pressure difference ``dp`` [Pa]: D dp / 2 pi."""
    return prm.motor_displacement * dp / (2.0 * math.pi)


def validation(prm: Params) -> Scenario:
    """Paper section 3 / figures 12-14: flywheel to about +3000 rpm, back to 0, to -3000 rpm.

    Open-loop solenoid profiles like figure 12: forward current ramps from the threshold
    to the full-stroke current, holds, ramps back; then the reverse current does the same.
    Negligible external load (only shaft friction).
    """
    i0 = prm.solenoid_threshold_current
    i1 = prm.stroke_current
    fwd = Profile.points((0.0, 0.0), (0.5, i0), (2.5, i1), (5.0, i1), (7.0, i0), (7.01, 0.0))
    rev = Profile.points((0.0, 0.0), (7.5, 0.0), (7.51, i0), (9.5, i1), (12.0, i1),
                         (14.0, i0), (14.01, 0.0))
    inputs = Inputs(forward_current=fwd, reverse_current=rev,
                    pump_speed_rpm=Profile.constant(VALIDATION_PUMP_SPEED_RPM))
    return Scenario("validation", inputs, t_end=16.0, output_dt=1e-3,
                    description="motor with flywheel to +3000 rpm, back to zero, to -3000 rpm")
