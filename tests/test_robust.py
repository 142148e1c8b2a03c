"""Robust design (issue 36): the share estimator on cases whose share is known, the full
model's proof and its interval, the search's answer against the analytic nearest design,
and the command's bad input.

The known cases are a linear "model" of the neutral pressures in the motor's friction
(the field the example tolerances make dominant): with a normal friction of sd 5 % of its
value, the share above 30 psi is a normal tail, exact."""
import json

import numpy as np
import pandas as pd
import pytest
from scipy.special import ndtr, ndtri

from dataset.space import DesignSpace
from pipelines.design import robust, robust_proof, tolerance_file
from pipelines.design.queries import Loaded, nominal_design
from pipelines.design.robust_share import CloudShares
from surrogate.base import Surrogate
from surrogate.data import CTQS
from surrogate.space import Dim, InputSpace

from helpers import ROOT, run_hst

TOLERANCES = ROOT / "pipelines" / "example_tolerances.toml"
SLOPE_PSI = 30.0        # neutral pressure per N m of Coulomb friction (dp = 2 pi T / D)
F_LIMIT = 0.96          # the friction at which the neutral pressure reaches 30 psi
SD_PCT = 5.0            # the example file's friction tolerance


class LinearNeutral(Surrogate):
    """Neutral pressures linear in the motor's Coulomb friction, 30 psi at ``F_LIMIT``;
    a small constant std (a calibrated band of 0.01 psi)."""

    name = "linear"
    supports_std = True

    def _fit(self, X, Y):
        pass

    def _predict(self, X, return_std, wanted=None):
        j = self.space_.names.index("motor_coulomb_torque")
        y = 30.0 + SLOPE_PSI * (X[:, j] - F_LIMIT)
        mean = np.column_stack([y, y, np.full(len(X), 200.0), np.full(len(X), 2.5)])
        return mean, (np.full_like(mean, 0.005) if return_std else None)


def exact_share(friction: float) -> float:
    """P(friction of a built unit > F_LIMIT), friction ~ N(x0, sd_pct of x0)."""
    return float(ndtr((friction - F_LIMIT) / (SD_PCT / 100 * friction)))


@pytest.fixture(scope="module")
def linear():
    ds = DesignSpace.default()
    space = InputSpace(tuple(Dim(p.name, p.lo, p.hi, p.scale, p.unit, p.nominal)
                             for p in ds.parameters))
    X = pd.DataFrame([nominal_design(space)] * 2)
    Y = pd.DataFrame([[28.0, 28.0, 200.0, 2.5]] * 2, columns=list(CTQS))
    m = LinearNeutral().fit(X, Y, space=space)
    manifest = {"space": ds.parameters_list()}
    return Loaded(m, {"ref": "linear", "manifest": manifest})


@pytest.fixture(scope="module")
def tf():
    return tolerance_file.read(TOLERANCES)


def centre(lm, friction: float) -> np.ndarray:
    c = nominal_design(lm.model.space_)
    c["pump_speed_rpm"], c["motor_coulomb_torque"] = 710.0, friction
    return np.array([[c[n] for n in lm.model.space_.names]])


@pytest.mark.parametrize("friction", [0.95, 0.90, 0.86, 0.83])
def test_the_importance_sampling_share_is_the_exact_tail(linear, tf, friction):
    """From 42 % down to 0.09 %: the estimate within 4 standard errors of the exact share,
    and the standard error a few percent of it, where a plain sample of the same 3072
    units would see a handful of units or none."""
    est = CloudShares(linear.model, tf).estimate(centre(linear, friction))[0]
    p = exact_share(friction)
    assert abs(est.share - p) < 4 * est.se, (est.share, p, est.se)
    assert est.se < 0.06 * p
    assert est.lo <= p <= est.hi
    # FORM is exact on a limit state linear in the normal scores: share = Phi(-beta)
    assert est.beta["neutral_pressure_fn_psi"] == pytest.approx(-float(ndtri(p)), abs=0.02)


def test_common_random_numbers_make_the_share_smooth_in_the_design(linear, tf):
    """The same units for every candidate: along the friction the estimate is monotone,
    as the exact share is (a plain sample of fresh units is not)."""
    cs = CloudShares(linear.model, tf)
    C = np.vstack([centre(linear, f) for f in np.linspace(0.86, 0.92, 13)])
    s = [e.share for e in cs.estimate(C)]
    assert all(b > a for a, b in zip(s, s[1:]))


def exact_labeller(lm):
    """The "full model" of the proof test: the linear neutral pressures themselves."""
    def label(X):
        mean, _ = lm.model._predict(X[lm.model.space_.names].to_numpy(float), False)
        out = pd.DataFrame(mean, columns=list(CTQS))
        out["status"] = "ok"
        return out
    return label


def test_the_proof_interval_covers_the_known_share(linear, tf, tmp_path):
    """The proof's 95 % interval on 200 labels covers the exact share in at least 36 of
    40 independent proofs (a 95 % interval: 38 expected), and a 0.48 % share is confirmed
    below 1 % where a plain sample of 200 could not (1 of 200: upper bound 2.8 %)."""
    friction = 0.85
    p = exact_share(friction)
    cs = CloudShares(linear.model, tf)
    c = dict(zip(linear.model.space_.names, centre(linear, friction)[0]))
    covered, confirmed = 0, 0
    for seed in range(40):
        pr = robust_proof.prove(cs, linear, c, 0.01, 200, tmp_path, seed=seed,
                                labeller=exact_labeller(linear))
        covered += pr.lo <= p <= pr.hi
        confirmed += pr.status == "confirmed"
        assert pr.agrees and pr.units == 200
    assert covered >= 36 and confirmed >= 36, (covered, confirmed, p)


def test_few_failures_give_the_weight_bound_not_a_normal_interval():
    w = np.full(500, 0.5)
    s, se, lo, hi, kind = robust_proof.weighted_share(w, np.arange(500) < 2, 3.0)
    assert kind == "weight bound" and lo == 0.0
    assert hi == pytest.approx(3.0 * robust_proof.clopper_pearson(2, 500)[1])
    assert robust_proof.verdict(0.001, 0.009, 0.01) == "confirmed"
    assert robust_proof.verdict(0.011, 0.02, 0.01) == "refuted"
    assert robust_proof.verdict(0.005, 0.02, 0.01) == "undecided"


def test_operating_conditions_and_the_oil_move_only_when_named(linear):
    names = robust.movable(linear, {"pump_speed_rpm": 710.0})
    assert "motor_coulomb_torque" in names
    assert not {"pump_speed_rpm", "load_pressure_psi", "viscosity", "bulk_modulus"} & set(names)
    assert "viscosity" in robust.movable(linear, {}, ["viscosity"])
    with pytest.raises(ValueError, match="no_such_field is not a design parameter"):
        robust.movable(linear, {}, ["no_such_field"])


def test_the_nearest_design_is_the_analytic_one(linear, tf):
    """Only the friction moves the share: the nearest design lowers it, and only it, to
    where the exact share's upper end meets the target."""
    start = dict(zip(linear.model.space_.names, centre(linear, 0.93)[0]))
    res = robust.search(linear, tf, start, "nearest", target=0.01,
                        fixed={"pump_speed_rpm": 710.0})
    assert list(res.best.moved) == ["motor_coulomb_torque"]
    f = res.best.design["motor_coulomb_torque"]
    # exact: F_LIMIT / (1 + z_0.99 * 0.05), a little below for the band and the estimate
    f_exact = F_LIMIT / (1 + 2.3263 * SD_PCT / 100)
    assert f < f_exact and f == pytest.approx(f_exact, rel=0.01)
    assert res.best.estimate.hi <= 0.01


# --- the command -------------------------------------------------------------------------
def _robust(job, tmp_path, *extra):
    return run_hst(["robust", "--tolerances", str(TOLERANCES), "--model",
                    str(job["models"]), "--out", str(tmp_path / "r"), "--no-tracking",
                    "--set", "pump_speed_rpm=710", *extra])


@pytest.mark.parametrize("extra, words", [
    (["--nearest", "--target", "1.5"], ["--target", "1.5", "(0, 1)"]),
    (["--nearest"], ["--nearest needs --target"]),
    (["--nearest", "--target", "0.01", "--fix", "no_such=3"], ["no_such"]),
    (["--nearest", "--target", "0.01", "--fix", "motor_coulomb_torque=9"],
     ["motor_coulomb_torque", "9", "out of range"]),
    (["--nearest", "--target", "0.01", "--vary", "bogus_name"], ["bogus_name"]),
    (["--pareto", "no_ctq"], ["--pareto", "no_ctq", "not a CTQ"]),
    (["--nearest", "--target", "0.01", "--rounds", "0"], ["--rounds", "0"]),
])
def test_bad_input_is_named_with_exit_2(job, tmp_path, extra, words):
    rc, out, err = _robust(job, tmp_path, *extra)
    assert rc == 2 and "Traceback" not in err, err
    for w in words:
        assert w in err, (w, err)


def test_a_tolerance_file_without_spec_limits_is_refused(job, tmp_path):
    text = TOLERANCES.read_text()
    f = tmp_path / "nospec.toml"
    f.write_text(text[:text.index("[spec]")])
    rc, out, err = run_hst(["robust", "--tolerances", str(f), "--model", str(job["models"]),
                            "--nearest", "--target", "0.01", "--no-tracking",
                            "--out", str(tmp_path / "r")])
    assert rc == 2 and "[spec]" in err and "Traceback" not in err


def test_an_unreachable_target_says_the_lowest_share_and_where(job, tmp_path):
    rc, out, err = _robust(job, tmp_path, "--nearest", "--target", "1e-12", "--verify", "0",
                           "--fix", "motor_coulomb_torque=0.92")
    assert rc == 2 and "Traceback" not in err, err
    assert "lowest share" in err and " at " in err


def test_a_study_reports_the_answer_its_proof_and_a_design_file(linear, tf, tmp_path):
    """The whole study on the linear case, its full model the exact function: the nearest
    design confirmed below 1 % with 300 labels, the start's share from a plain sample
    beside it, the --json keys, a report whose first screen says what moved, and a design
    file that reads back to the found design."""
    import highfid
    from pipelines.design.queries import values_of_design
    from pipelines.design.robust_study import RobustStudy
    start = dict(zip(linear.model.space_.names, centre(linear, 0.93)[0]))
    study = RobustStudy(linear, tf, start, fixed={"pump_speed_rpm": 710.0},
                        out_dir=str(tmp_path), labeller=exact_labeller(linear))
    r = study.nearest(0.01, 300, 1, say=lambda line: None)
    d = r.to_dict()
    for key in ("design", "moved", "share", "full_model", "confirmed", "rounds"):
        assert key in d
    assert d["confirmed"] and d["full_model"]["status"] == "confirmed"
    assert d["full_model"]["interval"][1] <= 0.01 and d["full_model"]["units"] == 300
    assert d["start"]["full_model"]["n"] == 200      # 26 % of the start's units outside
    assert d["start"]["full_model"]["lo"] <= exact_share(0.93) <= d["start"]["full_model"]["hi"]
    assert list(d["moved"]) == ["motor_coulomb_torque"] and len(d["rounds"]) == 1
    paths = study.write_report(r)
    first = paths["md"].read_text().split("## ")[0]
    assert "motor_coulomb_torque 0.93 -> " in first and "CONFIRMED" in first
    assert json.loads(paths["json"].read_text())["confirmed"] is True
    f = study.write_design(r.design, str(tmp_path / "robust.toml"))
    back = values_of_design(linear, highfid.Params.from_toml(f))
    assert back["motor_coulomb_torque"] == pytest.approx(r.design["motor_coulomb_torque"])
