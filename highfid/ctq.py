"""CTQ extraction (MODEL.md section 4): neutral pressures, starting torque, torque ripple.

Every model of the project predicts these four numbers under these definitions:

* ``neutral_pressure_fn_psi`` / ``neutral_pressure_rn_psi``: mean of |p1 - p2| over
  whole cycles of the settled neutral state at the end of the forward- /
  reverse-to-neutral run (``neutral_pressure_psi``): whole motor pitches while the
  motor creeps; while it is stalled, the mean of the two levels that the loop holds with
  4 and with 5 motor pistons on the high-pressure kidney, each over whole pump
  revolutions (``stalled``: the stop angle is history). A motor that creeps by less
  than a pitch in the longest window (MAX_NEUTRAL_WINDOW_S) gets the sub-pitch estimate
  instead (SUB_PITCH_METHOD, ``pitch_fit``), the pitch-periodic part removed, with its
  error bound (``settled_neutral``'s ``info``; ``<ctq>_error_bound_psi`` of
  ``evaluate_ctqs`` with ``strict=False``).
* ``starting_torque_nm``: peak |motor shaft torque| of the start from rest.
* ``torque_ripple_pct``: motor torque peak-to-peak over its mean, in percent, over whole
  motor revolutions of the steady loaded window (the loaded phase of the forward run);
  the peak-to-peak of each revolution, averaged over the window's revolutions.

Settling guard: each windowed CTQ is also computed over the window of twice the length
(ending at the same time); if the two differ by more than SETTLE_TOL the window has not
settled and ``NotSettledError`` is raised (or, with ``strict=False``, the CTQ is
reported with ``<name>_settled = False``): a wrong number is never returned quietly.

The estimators are in ``_ctq_estimators``, the scenario runs in ``_ctq_runs`` and the
settling policy in ``_ctq_settling``; this module holds the CTQs of a design
(``evaluate_ctqs``) and names the others' public parts.
"""
from __future__ import annotations

import time

import numpy as np

from .params import Params
from .simulate import SolverSettings, check_run_arguments
from ._ctq_estimators import (BEAT_PERIOD_RAD, MIN_PITCHES, MOTOR_PITCH_RAD,  # noqa: F401
                              STALLED_PITCH_FRACTION, CreepTooSlowError, NotSettledError,
                              hann_mean, neutral_pressure_psi, neutral_regime,
                              starting_torque_nm, torque_ripple_pct, whole_cycles,
                              whole_revolutions)
from ._ctq_runs import (RIPPLE_LTE_FACTOR, START_AFTER_PEAK_S,  # noqa: F401
                        START_BELOW_PEAK, START_CHUNK_S, extend_to_neutral, ripple_settings,
                        run_start, run_to_neutral, run_with_ripple_window)
from ._ctq_settling import (HANN_PITCHES, MAX_NEUTRAL_WINDOW_S,  # noqa: F401
                            NEUTRAL_SETTLE_ABS_PSI, NEUTRAL_WINDOW_GROWTH, SETTLE_TOL,
                            SETTLE_TRIES, STALLED_METHOD, settled_neutral, settled_pair,
                            settled_ripple, settled_sub_pitch, settled_value,
                            stalled_levels)

CTQ_NAMES = ("neutral_pressure_fn_psi", "neutral_pressure_rn_psi", "starting_torque_nm",
             "torque_ripple_pct")


def neutral_pressure_fn_psi(params: Params, settings=None) -> float:
    """Forward-to-neutral pressure [psi] of ``params`` (settled; see ``settled_neutral``)."""
    return settled_neutral(params, 1, settings)[0]


def neutral_pressure_rn_psi(params: Params, settings=None) -> float:
    """Reverse-to-neutral pressure [psi] of ``params`` (settled; see ``settled_neutral``)."""
    return settled_neutral(params, -1, settings)[0]


def evaluate_ctqs(params: Params, settings: SolverSettings | None = None,
                  strict: bool = True) -> dict:
    """Run the CTQ scenarios on ``params`` and return the four CTQs plus ``wall_s``.

    Three runs: forward-to-neutral (its loaded phase also gives the torque ripple),
    reverse-to-neutral and the start from rest. Raises ``SimulationError`` when a run
    fails and ``NotSettledError`` when a window has not settled (unless ``strict`` is
    False, which adds ``<ctq>_settled`` flags instead, and ``<ctq>_error_bound_psi`` for
    the two neutral pressures: the bound of a sub-pitch estimate, NaN for a whole-cycle
    mean; see ``settled_neutral``).
    """
    check_run_arguments(params, None, settings)
    t0 = time.perf_counter()
    out: dict = {}
    flags: dict = {}
    bounds = {"neutral_pressure_fn_psi": {}, "neutral_pressure_rn_psi": {}}
    fn_v, fn_ok, fn_res = settled_neutral(params, 1, settings, strict, ripple=True,
                                          info=bounds["neutral_pressure_fn_psi"])
    out["neutral_pressure_fn_psi"], flags["neutral_pressure_fn_psi"] = fn_v, fn_ok
    a, b = fn_res.scenario.meta["ripple_window"]
    rip, ok = settled_value(torque_ripple_pct, fn_res.signals, a, b, "torque_ripple_pct",
                            strict=False)
    if not ok:
        rip, ok = settled_ripple(params, settings, strict)
    out["torque_ripple_pct"], flags["torque_ripple_pct"] = rip, ok
    rn_v, rn_ok, _ = settled_neutral(params, -1, settings, strict,
                                     info=bounds["neutral_pressure_rn_psi"])
    out["neutral_pressure_rn_psi"], flags["neutral_pressure_rn_psi"] = rn_v, rn_ok
    st = run_start(params, settings).signals
    try:
        out["starting_torque_nm"] = starting_torque_nm(st)
        flags["starting_torque_nm"] = True
    except NotSettledError:
        if strict:
            raise
        out["starting_torque_nm"] = float(np.abs(st["motor_torque_nm"]).max())
        flags["starting_torque_nm"] = False
    result = {k: out[k] for k in CTQ_NAMES}
    if not strict:
        result.update({f"{k}_settled": flags[k] for k in CTQ_NAMES})
        result.update({f"{k}_error_bound_psi": v["error_bound_psi"] for k, v in bounds.items()})
    result["wall_s"] = time.perf_counter() - t0
    return result
