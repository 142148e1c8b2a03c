"""How long each phase of the CTQ runs lasts, and the step of the neutral phase: the
formulation of the labels (MODEL.md 4 defines the CTQs; this is how they are reached).

``SolverSettings.formulation`` names one of FORMULATIONS (``hst dataset generate
--formulation`` pins one in a new data set). ``reference`` (the default) is
the formulation of every label so far, the reference that ``hst dataset repeat
--perturb reference`` compares a data set's labels with. ``trimmed`` keeps the labels
within their repeatability for 1.08x less CPU (its docstring has the measurement).
``fast`` is a trial of issue 24, selectable but not the default. On the nominal and 10 LHS designs it gives the
reference's CTQs within 0.095 psi and 0.017 %-points, for a median CPU 1.44x lower
(``benchmarks/ctq_speed.py --formulations reference,fast --designs 10``). Over 100
designs of a 1000-design set
(``hst dataset repeat --perturb all`` on a copy labelled with it) it misses the
repeatability the labels must keep. The stalled designs' forward and reverse neutral
pressures, equal to 0.0003 psi under the reference, differ by up to 0.21 psi, and they
move by up to 0.69 psi against the reference. The ripple of low-speed designs moves by
up to 0.083 %-points (limit 0.03). One stalled design did not settle under a 600 psi
loaded phase. The issue-24 note has the table. At the code of session 12, on the 96
designs of a reference data set (seed 7), the trial moves the neutral pressures by up to
0.40 psi (two stalled designs above 0.2) and the ripple by up to 0.071 %-points (eight
designs above 0.03, five of them below 760 rpm), and one 1800 rpm design does not
settle. Re-running the worst of them with one cut undone at a time: the ripple errors
are all the 0.3 s of ripple settling (0.6 s gives the reference's ripple exactly); the
stalled designs need both the 2 s of neutral settling and the reference step (either
alone leaves them 0.1-0.5 psi off, both the reference's value), and on them the trial
is 2-3x slower than the reference, its unsettled windows moved and lengthened. Undoing
these three gives ``trimmed``. The trial formulation keeps every
definition and every guard (the doubled windows, whole pitches, whole
beats, the stalled motor's two levels) and spends less simulated time where the
reference measured more than the CTQs need:

* the forward run's loaded phase: 0.3 s instead of 0.6 before the doubled ripple window
  (the run starts at the loaded operating point and the dynamometer damps the
  line/flywheel mode within tenths of a second). The ripple window itself stays 2 s: at
  1 s the beat of the pump's and the motor's ripple moved the ripple of 12 designs of
  the default space by up to 0.034 %-points against the 2 s window, more than the 0.03
  the labels must repeat within;
* the reverse run's loaded phase: 0.4 s instead of 1.6;
* the neutral settling: 1 s instead of 2 before the doubled window opens, and a
  shortest window of 1 s (a creeping motor's window still grows to hold
  ``ctq.HANN_PITCHES`` whole pitches). A window that has not settled is first moved one
  window later (``unsettled_shifts``) instead of lengthened 2.5-fold: it held the end of
  the transient, not too few cycles;
* the neutral phase integrated with twice the largest step (``neutral_dt_factor``):
  the pump still turns at full speed, but at zero stroke the port transitions carry
  tens of psi, and the local-error control still shortens the step where it must.
"""
from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class Formulation:
    """Phase lengths [s] of the CTQ runs and the neutral phase's step factor.

    Attributes
    ----------
    name : str
        Its name.
    ripple_settle_s, ripple_window_s, reverse_loaded_s, neutral_settle_s, neutral_window_s : float
        The phase lengths [s] (above).
    neutral_dt_factor : float
        Factor on the neutral phase's largest step.
    unsettled_shifts : int
        Window shifts before lengthening.
    """

    name: str
    ripple_settle_s: float
    """Loaded time before the doubled ripple window opens."""
    ripple_window_s: float
    """Ripple window (the guard doubles it)."""
    reverse_loaded_s: float
    """Loaded phase of the reverse-to-neutral run (it gives no ripple)."""
    neutral_settle_s: float
    """Neutral time before the doubled neutral window opens."""
    neutral_window_s: float
    """Shortest neutral window (the guard doubles it; ``ctq`` lengthens it)."""
    neutral_dt_factor: float
    """Largest step of the neutral phase, as a multiple of ``SolverSettings.dt``."""
    unsettled_shifts: int = 0
    """Times a neutral window that has not settled is moved one window later (the
    settling lengthened, the window kept) before it is lengthened instead
    (``ctq.settled_neutral``)."""

    @property
    def ripple_loaded_s(self) -> float:
        """Loaded phase of the run that gives the ripple: settling plus the doubled window.

        Returns
        -------
        float
            ripple_settle_s + 2 ripple_window_s [s].
        """
        return self.ripple_settle_s + 2.0 * self.ripple_window_s


REFERENCE = Formulation("reference", ripple_settle_s=0.6, ripple_window_s=2.0,
                        reverse_loaded_s=1.6, neutral_settle_s=2.0, neutral_window_s=2.0,
                        neutral_dt_factor=1.0)
FAST = Formulation("fast", ripple_settle_s=0.3, ripple_window_s=2.0, reverse_loaded_s=0.4,
                   neutral_settle_s=1.0, neutral_window_s=1.0, neutral_dt_factor=2.0,
                   unsettled_shifts=3)
TRIMMED = Formulation("trimmed", ripple_settle_s=0.6, ripple_window_s=2.0,
                      reverse_loaded_s=0.4, neutral_settle_s=2.0, neutral_window_s=1.0,
                      neutral_dt_factor=1.0, unsettled_shifts=3)
"""The fast trial less the three cuts that moved labels (issue 24, session 12): the
reference's 0.6 s of loaded settling before the ripple window, its 2 s of neutral
settling and its neutral step. It keeps the trial's 0.4 s reverse loaded phase, the 1 s
shortest neutral window (a creeping motor's still grows to two whole pitches) and the
window moved later before it is lengthened.

On the 96 designs of a data set made with it (``hst dataset generate --formulation
trimmed``, seed 7, a quarter on the faces) ``hst dataset repeat --perturb all`` keeps
every label within the issue's bounds: against the reference 0.148 psi at most, the
starting torque and the ripple unchanged (the forward run's loaded phase is the
reference's), and under the step, smoothing and load perturbations 0.162 psi, 0.027 N m
and 0.013 %-points at most; R^2 ceilings 0.99998 or more, the ripple's 0.99980. It is
only 1.08x cheaper: median CPU per design over 33 designs 2.241 -> 2.080 s, the slowest
4.67 -> 4.04 s (``benchmarks/ctq_speed.py --formulations reference,trimmed --designs 32``);
1.10x on 10 boundary designs, whose slowest is not faster."""
FORMULATIONS = {f.name: f for f in (REFERENCE, FAST, TRIMMED)}
DEFAULT = REFERENCE.name


def formulation(name: str) -> Formulation:
    """The formulation called ``name`` (ValueError naming the choices otherwise).

    Parameters
    ----------
    name : str
        ``reference``, ``fast`` or ``trimmed``.

    Returns
    -------
    Formulation
        The formulation.

    Raises
    ------
    ValueError
        An unknown name (the choices listed).
    """
    try:
        return FORMULATIONS[name]
    except (KeyError, TypeError):
        raise ValueError(f"formulation = {name!r} is not a formulation; choices: "
                         f"{', '.join(FORMULATIONS)}") from None
