"""The formulations of the CTQ runs (``highfid.formulation``): the reference is the
default and the scenario constants; the fast trial and the trimmed formulation label the
nominal like it in fewer integration steps (over 96 designs the trimmed one does too,
the fast trial does not: see their docstrings)."""
import pytest

import highfid
from highfid import ctq, formulation, scenarios as S


def test_the_reference_formulation_is_the_scenario_constants():
    """The reference is the formulation every label up to issue 24 came from."""
    f = formulation.REFERENCE
    assert (f.ripple_settle_s, f.ripple_window_s, f.reverse_loaded_s, f.neutral_settle_s,
            f.neutral_window_s, f.neutral_dt_factor, f.unsettled_shifts) == (
        S.RIPPLE_SETTLE_S, S.RIPPLE_WINDOW_S, S.LOADED_END_S, S.NEUTRAL_SETTLE_S,
        S.NEUTRAL_WINDOW_S, 1.0, 0)
    prm = highfid.Params.nominal()
    assert S.forward_to_neutral(prm, f).t_end == pytest.approx(
        S.RIPPLE_LOADED_S + S.DESTROKE_S + S.NEUTRAL_SETTLE_S + 2 * S.NEUTRAL_WINDOW_S)
    s = highfid.SolverSettings(formulation="reference")
    assert s.neutral() is s                          # one piece, the step unchanged
    fast = highfid.SolverSettings(formulation="fast")
    assert fast.neutral().dt == 2 * fast.dt


@pytest.mark.slow
def test_fast_labels_the_nominal_like_the_reference_in_fewer_steps():
    """Both neutral pressures within 0.2 psi and the ripple within 0.03 %-points of the
    reference (the repeatability issue 24 asks for), from at most 60 % of its steps."""
    prm = highfid.Params.nominal()
    ref, fast = _labels(prm, "reference"), _labels(prm, "fast")
    assert abs(fast[0] - ref[0]) <= 0.2 and abs(fast[1] - ref[1]) <= 0.2, (ref, fast)
    assert abs(fast[2] - ref[2]) <= 0.03, (ref, fast)
    assert fast[3] <= 0.6 * ref[3], (ref[3], fast[3])


def _labels(prm, name):
    """(fn, rn, ripple, steps of the two neutral runs) of ``prm`` under formulation
    ``name``, each window settled."""
    s = highfid.SolverSettings(formulation=name)
    fn, ok1, r1 = ctq.settled_neutral(prm, 1, s, ripple=True)
    rn, ok2, r2 = ctq.settled_neutral(prm, -1, s)
    a, b = r1.scenario.meta["ripple_window"]
    rip, ok3 = ctq.settled_value(ctq.torque_ripple_pct, r1.signals, a, b, "ripple",
                                 strict=False)
    assert ok1 and ok2 and ok3
    return fn, rn, rip, r1.stats["steps"] + r2.stats["steps"]


def test_trimmed_labels_the_nominal_like_the_reference_in_fewer_steps():
    """The trimmed formulation keeps the reference's ripple window exactly (the same 0.6 s
    of loaded settling before it) and its neutral pressures within 0.2 psi, from fewer
    steps (the shorter reverse loaded phase)."""
    prm = highfid.Params.nominal()
    ref, trim = _labels(prm, "reference"), _labels(prm, "trimmed")
    assert abs(trim[0] - ref[0]) <= 0.2 and abs(trim[1] - ref[1]) <= 0.2, (ref, trim)
    assert trim[2] == ref[2], (ref, trim)
    assert trim[3] < ref[3], (ref[3], trim[3])
