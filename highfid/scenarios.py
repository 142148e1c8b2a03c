"""Scenarios of MODEL.md section 4, written in terms of ``Params`` fields.

A scenario is a declarative object: input profiles (``profiles.Inputs``), a duration,
an output grid, and the initial motor speed. Factories build each from a ``Params``
(its operating point: ``pump_speed_rpm``, ``load_pressure_psi``, ``stroke_current``).
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from .formulation import DEFAULT as DEFAULT_FORMULATION, Formulation, formulation
from .params import PSI, RPM, Params
from .profiles import Inputs, Profile


@dataclass(frozen=True)
class Scenario:
    """A test-bench sequence: what is applied, for how long, and what is recorded.

    Attributes
    ----------
    name : str
        The scenario's name (``SCENARIOS``).
    inputs : Inputs
        The input profiles.
    t_end : float
        End of the run [s].
    output_dt : float
        Output step [s] of the fine grid.
    coarse_after, coarse_dt, fine_span
        Where the output grid is coarse, and its step [s] (above).
    initial_motor_speed_rpm : float
        Motor speed at the start [rpm].
    initial_stroke, initial_side_dp
        The swash and the loop pressure at the start (above).
    description : str
        In words, for titles.
    meta : dict
        The windows of its CTQs (``neutral_window``, ``ripple_window``, ``neutral_start``
        [s]) and what made them.
    """

    name: str
    inputs: Inputs
    t_end: float
    output_dt: float = 1e-3
    coarse_after: float | None = None
    """Time [s] after which the output grid is ``coarse_dt`` (a long, slow phase)."""
    coarse_dt: float = 2e-4
    fine_span: tuple[float, float] | None = None
    """(start, end) [s]: the output grid is ``output_dt`` only inside, ``coarse_dt``
    outside (instead of ``coarse_after``): the signals of a long run are re-evaluated
    finely only where a CTQ reads them. The integration does not depend on the grid."""
    initial_motor_speed_rpm: float = 0.0
    initial_stroke: float = 0.0
    """Initial swash angle as a signed fraction of the maximum angle."""
    initial_side_dp: float = 0.0
    """Initial p1 - p2 [Pa] (the high side starts this far above charge pressure)."""
    description: str = ""
    meta: dict = field(default_factory=dict)

    def output_times(self) -> np.ndarray:
        """The output grid: ``output_dt`` over ``fine_span`` (default: up to
        ``coarse_after``, or all of the run), ``coarse_dt`` elsewhere.

        Returns
        -------
        numpy.ndarray
            The output times [s], increasing, from 0 to ``t_end``.
        """
        if self.fine_span is not None:
            a, b = (min(max(v, 0.0), self.t_end) for v in self.fine_span)
        else:
            a, b = 0.0, self.t_end if self.coarse_after is None else min(self.coarse_after,
                                                                          self.t_end)
        parts = [_grid(0.0, a, self.coarse_dt), _grid(a, b, self.output_dt),
                 _grid(b, self.t_end, self.coarse_dt)]
        t = np.concatenate([p for p in parts if p.size])
        return np.unique(t)


def _grid(a: float, b: float, dt: float) -> np.ndarray:
    """a, a + dt, ..., b (the last interval shortened or lengthened to end at b)."""
    if b <= a + 1e-12:
        return np.array([a])
    m = max(int(round((b - a) / dt)), 1)
    return np.linspace(a, b, m + 1)


VALIDATION_PUMP_SPEED_RPM = 3100.0
"""Pump speed of the validation run: the 49 cc motor reaches about 3000 rpm on the
49 cc pump at full stroke (paper section 3: "around 3000 rpm in one direction")."""


def load_torque_for_pressure(prm: Params, dp: float, omega_m: float = 0.0) -> float:
    """Load torque [N m] that holds a loop pressure difference ``dp`` [Pa] at ``omega_m``.

    The motor's ideal torque D dp / (2 pi) less the losses the motor itself takes at
    that speed: Coulomb and viscous shaft friction and the slipper drag (paper eq 24),
    so that the loop, not the load, sees ``dp`` (MODEL.md 4: "the loop runs at the load
    pressure").

    Parameters
    ----------
    prm : Params
        The design.
    dp : float
        The loop pressure difference [Pa].
    omega_m : float
        Motor speed [rad/s].

    Returns
    -------
    float
        The load torque [N m], not below 0.

    Examples
    --------
    The nominal motor, 9 pi / 4 17.74e-3^2 2 33.9e-3 tan(18 deg) = 4.9006e-5 m^3/rev
    (``params.displacement``), at 100 bar: D dp / (2 pi) = 4.9006e-5 1e7 / (2 pi) =
    77.99 N m, all of it at rest, where the losses are nil:

    >>> round(load_torque_for_pressure(Params.nominal(calibrated=False), 1e7), 2)
    77.99
    """
    from .motor import slipper_drag_force
    ideal = prm.motor_displacement * dp / (2.0 * math.pi)
    w = abs(omega_m)
    _, k_slip = slipper_drag_force(prm.viscosity, 1.0, prm.motor_pitch_radius,
                                   prm.slipper_outer_radius, prm.slipper_inner_radius,
                                   prm.slipper_film)
    losses = (prm.motor_coulomb_torque if w > 0 else 0.0) + prm.motor_viscous_friction * w \
        + 9 * prm.motor_pitch_radius * k_slip * w
    return max(ideal - losses, 0.0)


def validation(prm: Params) -> Scenario:
    """Paper section 3 / figures 12-14: flywheel to about +3000 rpm, back to 0, to -3000 rpm.

    Open-loop solenoid profiles like figure 12: forward current ramps from the threshold
    to the full-stroke current, holds, ramps back; then the reverse current does the same.
    Negligible external load (only shaft friction).

    Parameters
    ----------
    prm : Params
        The design.

    Returns
    -------
    Scenario
        The validation run.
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


# --- CTQ scenarios (MODEL.md section 4) --------------------------------------------------
DYNO_GAIN = 10.0
"""Speed-control gain [N m s/rad] of the test-bench dynamometer that loads the motor.

It holds the motor near the flow-matched speed while the load torque sets the loop
pressure, and damps the line/flywheel resonance (damping ratio ~0.5 at nominal values)
so that a loaded window settles within a few tenths of a second."""

LOADED_END_S = 1.6
"""End of the loaded full-stroke phase [s] of a neutral-pressure run that gives no ripple
(the reverse run): the line/flywheel transient of the start has decayed. Not shorter:
at 0.4 s the reverse neutral pressure of 8 of 9 designs of the default space moved by
at most 0.04 psi, but one (55 um null offset, +1.5 deg plate index) by 0.33 psi, far
outside its repeatability (0.073 psi, ``hst dataset repeat``)."""
RIPPLE_WINDOW_S = 2.0
"""Ripple window [s] at the end of a loaded phase (whole motor revolutions inside). The
peak-to-peak of single revolutions swings with the beat of the pump's and the motor's
ripple (a few tenths of a second, ``ctq.BEAT_PERIOD_RAD``): over 0.5 s the window's
value moves by up to 4 % with where it cuts the beat, over 2 s by 0.2 %."""
RIPPLE_SETTLE_S = 0.6
"""Time [s] of the loaded phase before the doubled ripple window opens."""
RIPPLE_LOADED_S = RIPPLE_SETTLE_S + 2.0 * RIPPLE_WINDOW_S
"""Loaded phase [s] of a run that gives the torque ripple (the forward-to-neutral CTQ
run): the settling guard compares the window with the doubled one."""
DESTROKE_S = 0.2
"""Duration [s] of the ramp of current, load and dyno speed to zero."""
NEUTRAL_SETTLE_S = 2.0
"""Time [s] at neutral before the doubled neutral-pressure window opens: the loop and
flywheel transient of the destroke has decayed by then (the swash returns within
tens of ms; the motor is creeping or stalled after about 1.5 s)."""
NEUTRAL_WINDOW_S = 2.0
"""Shortest neutral-pressure window [s], at the end of the run; the run holds twice this
window after NEUTRAL_SETTLE_S (the settling guard compares the window with the doubled
one). ``ctq`` lengthens it to whole cycles of a slowly creeping motor."""
START_RUN_S = 0.8
"""Length [s] of the start-from-rest run."""
STROKE_STEP_S = (0.02, 0.03)
"""The start's forward current ramps from zero to the stroke current between these times
[s] (a step over 10 ms)."""


def _matched_motor_speed_rpm(prm: Params) -> float:
    """Motor speed [rpm] that swallows the full-stroke pump flow: n_p D_p / D_m."""
    return prm.pump_speed_rpm * prm.pump_displacement / prm.motor_displacement


def to_neutral(prm: Params, direction: int, window_s: float = None,
               loaded_s: float = None, phases: Formulation | None = None) -> Scenario:
    """Full stroke under load, then currents and load to zero (MODEL.md 4, paper 4).

    direction +1: forward to neutral (side 1 high); -1: reverse to neutral. The run starts
    at the loaded operating point (swash at full stroke, motor at the flow-matched speed,
    high side at ``load_pressure_psi``); the dynamometer holds it for ``loaded_s``
    (default ``Formulation.reverse_loaded_s``; the ripple window is its last
    ``ripple_window_s``), then
    the solenoid current, the load torque and the dyno gain ramp to zero over
    DESTROKE_S, and the loop settles at neutral with the motor free on its flywheel
    against its own friction (the flywheel is braked hydrostatically on the way). The
    neutral phase is ``neutral_settle_s`` plus twice ``window_s`` (default
    ``neutral_window_s``); the neutral window is its last ``window_s``. The output grid is
    fine (``output_dt``) only over the doubled ripple window of a run long enough to hold
    it, coarse (``coarse_dt``) elsewhere: nothing else needs the fine grid. The phase
    lengths are those of ``phases`` (default: the default formulation, ``formulation``;
    the constants of this module are the reference formulation's).

    Parameters
    ----------
    prm : Params
        The design.
    direction : int
        +1 forward, -1 reverse.
    window_s : float, optional
        The neutral window [s].
    loaded_s : float, optional
        The loaded phase [s].
    phases : Formulation, optional
        The phase lengths.

    Returns
    -------
    Scenario
        The run, its windows in ``meta``.

    Raises
    ------
    ValueError
        ``window_s`` not a time > 0, or ``direction`` not +-1.
    """
    f = phases or formulation(DEFAULT_FORMULATION)
    window_s = f.neutral_window_s if window_s is None else window_s
    if not (window_s > 0 and math.isfinite(window_s)):
        raise ValueError(f"window_s = {window_s!r} is out of range: a time > 0 s")
    if direction not in (1, -1):
        raise ValueError(f"direction must be +1 or -1, got {direction!r}")
    dp = prm.load_pressure_psi * PSI
    n_m = _matched_motor_speed_rpm(prm) * direction
    t_load = load_torque_for_pressure(prm, dp, n_m * RPM) * direction
    t1 = f.reverse_loaded_s if loaded_s is None else loaded_s
    t2 = t1 + DESTROKE_S
    t_end = t2 + f.neutral_settle_s + 2.0 * window_s
    i_cmd = Profile.points((0.0, prm.stroke_current), (t1, prm.stroke_current), (t2, 0.0))
    zero = Profile.constant(0.0)
    inputs = Inputs(
        forward_current=i_cmd if direction > 0 else zero,
        reverse_current=i_cmd if direction < 0 else zero,
        load_torque=Profile.points((0.0, t_load), (t1, t_load), (t2, 0.0)),
        pump_speed_rpm=Profile.constant(prm.pump_speed_rpm),
        dyno_gain=Profile.points((0.0, DYNO_GAIN), (t1, DYNO_GAIN), (t2, 0.0)))
    name = "forward_to_neutral" if direction > 0 else "reverse_to_neutral"
    # fine output where the ripple (and its settling guard) reads the torque: the
    # doubled ripple window and one motor revolution before it; none in a shorter run
    rev_s = 2.0 * math.pi / max(abs(n_m) * RPM, 1.0)
    fine = (t1 - 2.0 * f.ripple_window_s - 1.2 * rev_s, t1) \
        if t1 >= f.ripple_loaded_s - 1e-12 else (t1, t1)
    return Scenario(name, inputs, t_end=t_end, output_dt=5e-5, fine_span=fine,
                    initial_motor_speed_rpm=n_m, initial_stroke=float(direction),
                    initial_side_dp=dp * direction,
                    description=f"{'forward' if direction > 0 else 'reverse'} full stroke at "
                    f"{prm.load_pressure_psi:g} psi, {prm.pump_speed_rpm:g} rpm, then to neutral",
                    meta=dict(ripple_window=(max(t1 - f.ripple_window_s, 0.5 * t1), t1),
                              neutral_window=(t_end - window_s, t_end),
                              neutral_start=t2, loaded_end=t1))


def forward_to_neutral(prm: Params, phases: Formulation | None = None) -> Scenario:
    """Forward full stroke at the load pressure, then to neutral (``to_neutral``); its
    loaded phase (``Formulation.ripple_loaded_s``) also gives the torque ripple.

    Parameters
    ----------
    prm : Params
        The design.
    phases : Formulation, optional
        The phase lengths.

    Returns
    -------
    Scenario
        The run.
    """
    f = phases or formulation(DEFAULT_FORMULATION)
    return to_neutral(prm, 1, loaded_s=f.ripple_loaded_s, phases=f)


def reverse_to_neutral(prm: Params, phases: Formulation | None = None) -> Scenario:
    """Reverse full stroke at the load pressure, then to neutral (``to_neutral``).

    Parameters
    ----------
    prm : Params
        The design.
    phases : Formulation, optional
        The phase lengths.

    Returns
    -------
    Scenario
        The run.
    """
    return to_neutral(prm, -1, phases=phases)


def start_from_rest(prm: Params) -> Scenario:
    """Motor at rest on its flywheel, no external load; the pump strokes to full.

    The forward current steps (over 10 ms) to ``stroke_current`` at 20 ms; the high side
    rises until the motor breaks away and accelerates the flywheel (paper figures 15-16).

    Parameters
    ----------
    prm : Params
        The design.

    Returns
    -------
    Scenario
        The start, START_RUN_S long.
    """
    i = Profile.points((0.0, 0.0), (STROKE_STEP_S[0], 0.0), (STROKE_STEP_S[1], prm.stroke_current))
    inputs = Inputs(forward_current=i, pump_speed_rpm=Profile.constant(prm.pump_speed_rpm))
    return Scenario("start", inputs, t_end=START_RUN_S, output_dt=2e-4,
                    description="start from rest: pump strokes to full, motor on its flywheel")


def ripple(prm: Params, loaded_s: float = None, window_s: float = None,
           phases: Formulation | None = None) -> Scenario:
    """Steady full stroke at the load pressure (the loaded phase of ``forward_to_neutral``);
    the ripple window (default RIPPLE_WINDOW_S) closes at its end, held for ``loaded_s``
    (default RIPPLE_SETTLE_S plus twice the window).

    Parameters
    ----------
    prm : Params
        The design.
    loaded_s : float, optional
        The run's length [s].
    window_s : float, optional
        The ripple window [s].
    phases : Formulation, optional
        The phase lengths.

    Returns
    -------
    Scenario
        The run, its window in ``meta['ripple_window']``.
    """
    f = phases or formulation(DEFAULT_FORMULATION)
    window_s = f.ripple_window_s if window_s is None else window_s
    loaded_s = f.ripple_settle_s + 2.0 * window_s if loaded_s is None else loaded_s
    full = forward_to_neutral(prm, f)
    held = Inputs(forward_current=Profile.constant(prm.stroke_current),
                  load_torque=Profile.constant(full.inputs.load_torque(0.0)),
                  pump_speed_rpm=Profile.constant(prm.pump_speed_rpm),
                  dyno_gain=Profile.constant(DYNO_GAIN))
    return Scenario("ripple", held, t_end=loaded_s, output_dt=5e-5,
                    initial_motor_speed_rpm=full.initial_motor_speed_rpm,
                    initial_stroke=1.0, initial_side_dp=full.initial_side_dp,
                    description="steady forward full stroke at the load pressure",
                    meta=dict(ripple_window=(loaded_s - window_s, loaded_s)))


SCENARIOS = {"validation": validation, "forward_to_neutral": forward_to_neutral,
             "reverse_to_neutral": reverse_to_neutral, "start": start_from_rest,
             "ripple": ripple}
"""Scenario factories by name (the names ``hst sim`` accepts)."""


def reversal(prm: Params, t_end: float = 0.15) -> Scenario:
    """A loaded run that reverses: forward full stroke at the load pressure, then the
    swash is driven through neutral to full reverse while the flywheel still turns
    forward, so the loop pressure reverses (hydrostatic braking). Short enough for the
    stiff reference solver (``reference``): the check of the compiled integrator.

    Parameters
    ----------
    prm : Params
        The design.
    t_end : float
        The run's length [s].

    Returns
    -------
    Scenario
        The run.
    """
    full = forward_to_neutral(prm)
    i1 = prm.stroke_current
    fwd = Profile.points((0.0, i1), (0.02, i1), (0.06, 0.0))
    rev = Profile.points((0.0, 0.0), (0.06, 0.0), (0.10, i1))
    inputs = Inputs(forward_current=fwd, reverse_current=rev,
                    load_torque=full.inputs.load_torque,
                    pump_speed_rpm=Profile.constant(prm.pump_speed_rpm),
                    dyno_gain=Profile.constant(DYNO_GAIN))
    return Scenario("reversal", inputs, t_end=t_end, output_dt=5e-5,
                    initial_motor_speed_rpm=full.initial_motor_speed_rpm, initial_stroke=1.0,
                    initial_side_dp=full.initial_side_dp,
                    description="loaded forward run reversed through neutral")


SCENARIOS["reversal"] = reversal
