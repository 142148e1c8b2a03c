"""Issue 23: tolerance files, built units, the share outside spec and its allocation.

The analysis is checked on a linear stand-in model with known answers (a share of a
normal law, variance shares a_i^2 sd_i^2, the width that meets a share); the file checks
on the errors a designer makes. No CTQ value here stands in for the simulator's.
"""
import math

import numpy as np
import pandas as pd
import pytest
from scipy import stats

from pipelines.design import tolerance_file
from pipelines.design.tolerance import (allocation, analysis, full_model, sampling,
                                        sensitivity, surface)
from pipelines.design.tolerance_file import ToleranceFileError, parse_tolerances as parse
from surrogate.share import clopper_pearson
from surrogate.base import Surrogate
from surrogate.data import CTQS
from surrogate.space import Dim, InputSpace

SPACE = InputSpace((Dim("pump_speed_rpm", 700.0, 1800.0, unit="rpm"),
                    Dim("motor_coulomb_torque", 0.5, 1.4, unit="N m"),
                    Dim("viscosity", 0.010, 0.040, unit="Pa s"),
                    Dim("servo_null_offset", 40e-6, 130e-6, unit="m")))
CENTER = {"pump_speed_rpm": 710.0, "motor_coulomb_torque": 0.92, "viscosity": 0.026,
          "servo_null_offset": 86e-6}
SLOPE = {"motor_coulomb_torque": 30.0, "viscosity": 100.0, "servo_null_offset": -2e4}
"""d CTQ / d field of the stand-in (psi per field unit)."""


class Linear(Surrogate):
    """CTQ 0 and 1 = 28 + sum SLOPE (x - CENTER); CTQ 2 and 3 constant-free copies; a
    constant std of 0.1 when ``std``."""

    name = "linear"

    def __init__(self, std: float | None = 0.1):
        self.std = std
        self.supports_std = std is not None
        self.space_ = SPACE

    def _predict(self, X, return_std):
        y = 28.0 + sum(s * (X[:, SPACE.names.index(k)] - CENTER[k]) for k, s in SLOPE.items())
        Y = np.column_stack([y, y, 2 * y, 0.1 * y])
        return Y, (np.full_like(Y, self.std) if return_std else None)


class Loaded:
    def __init__(self, model):
        self.model, self.info, self.label = model, {}, "linear"


FILE = """
[tolerances]
name = "t"
[motor_coulomb_torque]
distribution = "normal"
sd_pct = 5.0
[viscosity]
distribution = "uniform"
plusminus = { value = 3.0, unit = "mPa s" }
[servo_null_offset]
distribution = "truncnormal"
sd_um = 6
lo_um = 76
hi_um = 96
[spec]
neutral_pressure_fn_psi = { max = 30.0 }
"""


# --- the file --------------------------------------------------------------------------------
def test_a_tolerance_file_reads_in_the_fields_units():
    tf = parse(FILE, "t.toml")
    t = {x.field: x for x in tf.tolerances}
    assert t["motor_coulomb_torque"].width(0.92) == pytest.approx(0.046)
    assert t["viscosity"].width(0.026) == pytest.approx(0.003)          # mPa s -> Pa s
    assert t["servo_null_offset"].spread == pytest.approx(6e-6)
    assert (t["servo_null_offset"].lo, t["servo_null_offset"].hi) == pytest.approx((76e-6, 96e-6))
    assert tf.specs == {"neutral_pressure_fn_psi": {"max": 30.0}}


@pytest.mark.parametrize("edit, where", [
    (("[viscosity]", "[viscosty]"), ("line 7", "viscosty", "did you mean viscosity")),
    (("sd_pct = 5.0", "sd_pct = -5.0"), ("line 6", "motor_coulomb_torque", "positive")),
    (('unit = "mPa s"', 'unit = "bar"'), ("line 9", "viscosity", "'bar' is not a unit")),
    (("sd_um = 6", "sd_bar = 6"), ("line 12", "servo_null_offset", "'bar'")),
    (("neutral_pressure_fn_psi = {", "neutral_pressure_psi = {"),
     ("line 16", "neutral_pressure_psi", "not a CTQ")),
    (('distribution = "uniform"', 'distribution = "gauss"'), ("line 8", "viscosity", "normal")),
    (("plusminus = {", "sd = {"), ("line 9", "viscosity", "takes plusminus")),
    (("lo_um = 76", "lo_um = 97"), ("line 13", "lo", "below hi")),
])
def test_a_bad_tolerance_file_names_file_line_and_field(edit, where):
    bad = FILE.replace(*edit)
    assert bad != FILE
    with pytest.raises(ToleranceFileError) as e:
        parse(bad, "t.toml")
    msg = str(e.value)
    assert msg.startswith("tolerance file t.toml")
    for w in where:
        assert w in msg, msg


def test_the_command_refuses_a_bad_file_with_exit_2_and_no_traceback(tmp_path, capsys):
    from pipelines.cli.main import main
    f = tmp_path / "t.toml"
    f.write_text(FILE.replace("sd_pct = 5.0", "sd_pct = -5.0"))
    assert main(["tolerance", "--tolerances", str(f), "--no-tracking"]) == 2
    err = capsys.readouterr().err
    assert "t.toml, line 6" in err and "motor_coulomb_torque" in err
    assert "Traceback" not in err


def test_a_correlation_must_make_a_valid_matrix():
    base = FILE + """
[[correlation]]
fields = ["motor_coulomb_torque", "viscosity"]
rho = 0.5
"""
    assert parse(base).correlation == {("motor_coulomb_torque", "viscosity"): 0.5}
    with pytest.raises(ToleranceFileError, match="has no tolerance"):
        parse(base.replace('"viscosity"]', '"bulk_modulus"]'))
    with pytest.raises(ToleranceFileError, match=r"\(-1, 1\)"):
        parse(base.replace("rho = 0.5", "rho = 1.5"))


def test_a_tolerance_the_model_does_not_vary_is_refused():
    tf = parse(FILE + '[bulk_modulus]\ndistribution = "normal"\nsd_pct = 2\n', "t.toml")
    with pytest.raises(ValueError, match="bulk_modulus.*not a design parameter"):
        tolerance_file.check_against_space(tf, SPACE, {**CENTER, "bulk_modulus": 1.5e9})
    wide = parse(FILE.replace("sd_pct = 5.0", "sd_pct = 40.0"), "t.toml")
    with pytest.raises(ValueError, match="outside the trained range"):
        tolerance_file.check_against_space(wide, SPACE, CENTER)


# --- the units -------------------------------------------------------------------------------
def test_units_follow_each_fields_distribution():
    tf = parse(FILE)
    X = sampling.units(tf, SPACE, CENTER, 20000, seed=1)
    assert (X.pump_speed_rpm == 710.0).all()
    m = X.motor_coulomb_torque
    assert m.mean() == pytest.approx(0.92, abs=1e-4) and m.std() == pytest.approx(0.046, rel=0.01)
    v = X.viscosity
    assert v.min() >= 0.023 and v.max() <= 0.029 and v.std() == pytest.approx(0.003 / math.sqrt(3), rel=0.01)
    s = X.servo_null_offset
    assert s.min() >= 76e-6 and s.max() <= 96e-6
    ref = stats.truncnorm((76 - 86) / 6, (96 - 86) / 6, loc=86e-6, scale=6e-6)
    assert stats.kstest(s, ref.cdf).statistic < 0.01


def test_a_correlation_is_kept_between_the_normal_scores():
    tf = parse(FILE + '[[correlation]]\nfields = ["motor_coulomb_torque", "viscosity"]\n'
               'rho = -0.6\n')
    X = sampling.units(tf, SPACE, CENTER, 20000, seed=2)
    u = stats.norm.ppf(np.clip((X.viscosity - 0.023) / 0.006, 1e-9, 1 - 1e-9))
    z = (X.motor_coulomb_torque - 0.92) / 0.046
    assert np.corrcoef(z, u)[0, 1] == pytest.approx(-0.6, abs=0.02)


# --- the answers -----------------------------------------------------------------------------
def _normal_only(sd_pct=5.0):
    return parse(f"""
[motor_coulomb_torque]
distribution = "normal"
sd_pct = {sd_pct}
[spec]
neutral_pressure_fn_psi = {{ max = 30.0 }}
""")


def test_the_share_above_spec_is_that_of_the_normal_law_with_the_model_error_around_it():
    """CTQ = 28 + 30 (T - 0.92): sd 30 x 0.046 = 1.38 psi, share above 30 = 1 - Phi(2 / 1.38)."""
    a = analysis.analyse(Loaded(Linear(0.1)), _normal_only(), CENTER, n=2 ** 16, sobol_n=256)
    r = a.summary.set_index("ctq").loc[CTQS[0]]
    exact = stats.norm.sf(2.0 / 1.38)
    assert r["share"] == pytest.approx(exact, abs=2e-3)
    assert r["share_lo"] == pytest.approx(stats.norm.sf((2.0 + 0.196) / 1.38), abs=3e-3)
    assert r["share_hi"] == pytest.approx(stats.norm.sf((2.0 - 0.196) / 1.38), abs=3e-3)
    assert r["share_lo"] < exact < r["share_hi"]
    assert r["cpk"] == pytest.approx(2.0 / (3 * 1.38), rel=0.01)
    assert r["sd"] == pytest.approx(1.38, rel=0.01)


def test_without_a_model_std_the_interval_is_the_sampling_error_alone():
    a = analysis.analyse(Loaded(Linear(None)), _normal_only(), CENTER, n=4000, sobol_n=64)
    r = a.summary.set_index("ctq").loc[CTQS[0]]
    lo, hi = clopper_pearson(r["n_outside"], 4000)
    assert (r["share_lo"], r["share_hi"]) == (lo, hi)


def test_clopper_pearson_none_of_n():
    lo, hi = clopper_pearson(0, 500)
    assert lo == 0.0 and hi == pytest.approx(1 - 0.025 ** (1 / 500), rel=1e-9)


def test_the_tolerance_ranking_is_the_share_of_variance_of_each_field():
    """Linear CTQ: the variance share of field i is (a_i sd_i)^2 / sum."""
    tf = parse(FILE)
    a = analysis.analyse(Loaded(Linear(0.1)), tf, CENTER, n=2000, sobol_n=4096)
    var = {"motor_coulomb_torque": (30 * 0.046) ** 2,
           "viscosity": (100 * 0.003) ** 2 / 3,
           "servo_null_offset": (2e4 * stats.truncnorm(-10 / 6, 10 / 6, scale=6e-6).std()) ** 2}
    tot = sum(var.values())
    s = a.sobol[a.sobol.ctq == CTQS[0]].set_index("field")
    for k, v in var.items():
        assert s.loc[k, "ST"] == pytest.approx(v / tot, abs=0.03)
        assert s.loc[k, "S1"] == pytest.approx(v / tot, abs=0.03)
    assert sensitivity.ranking(a.sobol, CTQS[0])[0] == "motor_coulomb_torque"


def test_allocation_finds_the_width_that_meets_the_target():
    """Share above 30 = sf(2 / (30 sd)) = 1 %: sd = 2 / (30 z_0.99) = 0.02866 N m."""
    tf = _normal_only(10.0)
    res = allocation.allocate(Loaded(Linear(None)), tf, CENTER, "motor_coulomb_torque",
                     [CTQS[0]], 0.01, n=2 ** 15, conservative=False)
    sd = res["tolerance"].width(0.92)
    assert res["feasible"] and sd == pytest.approx(2.0 / (30 * stats.norm.isf(0.01)), rel=0.01)
    assert res["share"] <= 0.01
    # with the model's error (std 0.1 psi) taken as an offset the width is narrower
    cons = allocation.allocate(Loaded(Linear(0.1)), tf, CENTER, "motor_coulomb_torque",
                      [CTQS[0]], 0.01, n=2 ** 15)
    assert cons["tolerance"].width(0.92) == pytest.approx(
        (2.0 - 0.196) / (30 * stats.norm.isf(0.01)), rel=0.02)


def test_allocation_says_when_another_tolerance_decides_the_share():
    tf = parse(FILE.replace("sd_pct = 5.0", "sd_pct = 9.0"))   # friction alone: 7 % above
    res = allocation.allocate(Loaded(Linear(None)), tf, CENTER, "servo_null_offset", [CTQS[0]], 0.01,
                     n=2 ** 14, conservative=False)
    assert not res["feasible"] and "other tolerances" in res["why"]


def test_full_model_comparison_of_identical_samples_is_exact():
    P = pd.DataFrame({c: np.linspace(25, 35, 200) for c in CTQS})
    F = P.copy()
    F["status"] = "ok"
    out = full_model.compare_full(P, F, {CTQS[0]: {"max": 30.0}})
    r = out["ctqs"][CTQS[0]]
    assert r["ks"] == 0.0 and r["rmse"] == 0.0
    assert r["full_share"] == pytest.approx(0.5) and r["full_share_lo"] < 0.5 < r["full_share_hi"]


def test_a_small_share_is_found_by_importance_sampling_at_the_failure_point():
    """Spec 34 psi: beta = 6 / 1.38 = 4.35, share sf(4.35) = 7e-6, which 10^4 plain units
    would miss; the FORM point and its importance sample give it (exact for a linear
    CTQ of a normal field)."""
    tf = parse(FILE.replace("max = 30.0", "max = 34.0"))
    tf.tolerances = [t for t in tf.tolerances if t.field == "motor_coulomb_torque"]
    tf.lines = {"motor_coulomb_torque": None}
    a = analysis.analyse(Loaded(Linear(0.1)), tf, CENTER, n=10_000, sobol_n=64)
    sm = a.small[CTQS[0]]
    assert sm["beta"] == pytest.approx(6.0 / 1.38, rel=1e-3)
    assert sm["share"] == pytest.approx(stats.norm.sf(6.0 / 1.38), rel=0.05)
    assert sm["lo"] < stats.norm.sf(6.0 / 1.38) < sm["hi"]
    assert sm["mpp"]["motor_coulomb_torque"] == pytest.approx(0.92 + 6.0 / 30.0, rel=1e-3)
    assert "importance sampling" in a.headline()[0]


# --- the command on a trained models directory (the main job's) -----------------------------
def test_the_command_reports_the_models_own_answer_and_logs_a_run(job, tmp_path):
    """On the job's models directory: the samples file holds every unit with the
    champion's own predictions, the report its first-screen answer, MLflow a run."""
    import json

    from helpers import run_hst
    from surrogate.registry import load_model
    f = tmp_path / "t.toml"
    f.write_text(FILE.replace("sd_um = 6", "sd_um = 4").replace("lo_um = 76", "lo_um = 80")
                 .replace("hi_um = 96", "hi_um = 92"))
    uri = f"sqlite:///{tmp_path}/mlruns.db"
    rc, out, err = run_hst(["tolerance", "--tolerances", str(f), "--model", str(job["models"]),
                            "--set", "pump_speed_rpm=900", "--n", "2000", "--sobol-n", "64",
                            "--samples-out", str(tmp_path / "u.parquet"), "--out",
                            str(tmp_path / "rep"), "--tracking-uri", uri, "--json"])
    assert rc == 0, err
    res = json.loads(out)
    U = pd.read_parquet(tmp_path / "u.parquet")
    champ = load_model(str(job["models"] / "champion"))
    names = champ.space_.names
    assert len(U) == 2000 and (U.pump_speed_rpm == 900.0).all()
    assert U.motor_coulomb_torque.std() > 0 and U.servo_damping.nunique() == 1
    P = champ.predict(U[names], return_std=champ.supports_std)
    srf = res["response_surface"]        # the units went through the checked surface
    assert srf["used"]
    for c in CTQS:                       # within the bound its check held it to
        bound = surface.SURFACE_TOL * srf["check"][c]["reference"]
        assert np.max(np.abs(U[c] - P[c])) <= bound
    share = float((U.neutral_pressure_fn_psi > 30.0).mean())
    fn = next(r for r in res["ctqs"] if r["ctq"] == CTQS[0])
    assert fn["share"] == pytest.approx(share, abs=1e-12)
    page = (tmp_path / "rep" / "tolerance.html").read_text()
    first = page[:page.index("<img")]
    assert f"{100 * share:.2f} % of units above 30" in first
    from mlflow import MlflowClient
    runs = MlflowClient(uri).search_runs([MlflowClient(uri).get_experiment_by_name(
        "hst-surrogate").experiment_id], "tags.`hst.stage` = 'tolerance'")
    assert len(runs) == 1 and runs[0].info.run_id == res["mlflow_run_id"]
    assert runs[0].data.metrics[f"{CTQS[0]}.share_outside"] == pytest.approx(share)


def test_full_model_units_are_a_data_set_that_resumes(job, tmp_path):
    """The full-model check labels units as a data set of their own: in order, each unit
    once; run again, nothing is labelled twice."""
    from helpers import Fake
    from pipelines.design.queries import load
    lm = load(str(job["models"]))
    tf = parse(FILE)
    center = {d.name: d.nominal if d.nominal is not None else 0.5 * (d.lo + d.hi)
              for d in lm.model.space_.dims}
    X = sampling.units(tf, lm.model.space_, center, 6, seed=3)
    fake = Fake()
    F = full_model.full_model_units(lm, X, tmp_path / "v", evaluator=fake, inline=True, progress=False)
    assert list(F.status) == ["ok"] * 6 and len(fake.calls) == 6
    np.testing.assert_allclose(F.starting_torque_nm, X.pump_speed_rpm / 10.0)
    again = full_model.full_model_units(lm, X, tmp_path / "v", evaluator=fake, inline=True,
                               progress=False)
    assert len(fake.calls) == 6
    pd.testing.assert_frame_equal(F, again)
    more = pd.concat([X.iloc[:2], sampling.units(tf, lm.model.space_, center, 3, seed=9)])
    F3 = full_model.full_model_units(lm, more, tmp_path / "v", evaluator=fake, inline=True,
                            progress=False)
    assert len(fake.calls) == 9 and list(F3.status) == ["ok"] * 5      # 3 new units
    # the labelled units join the model's data set as an infill batch, labels as they are
    import shutil

    from dataset import store
    from pipelines.design.infill import add_labelled
    d = tmp_path / "ds"
    shutil.copytree(job["dataset"], d)
    before = store.read_manifest(d)
    k = add_labelled(d, tmp_path / "v", {"purpose": "tolerance verify"})
    after = store.read_manifest(d)
    assert len(fake.calls) == 9                                         # nothing re-run
    assert after["n_designs"] == before["n_designs"] + 9
    assert after.get("n_boundary_test") == before.get("n_boundary_test")
    b = next(b for b in after["batches"] if b["batch"] == k)
    assert b["sampling"]["rule"] == "infill" and b["sampling"]["purpose"] == "tolerance verify"
    rows = store.load_dataset(d)
    got = rows[rows.batch == k].set_index("sample_id").starting_torque_nm
    np.testing.assert_allclose(np.sort(got), np.sort(np.r_[X.pump_speed_rpm,
                                                          more.pump_speed_rpm[2:]] / 10.0))
    assert add_labelled(d, tmp_path / "v", {"purpose": "again"}) is None
    from helpers import run_hst                 # the status of a set the tool extended
    rc, out, err = run_hst(["dataset", "status", "--dir", str(d)])
    assert rc == 0 and "Traceback" not in err and "infill" in out, err


class Kink(Linear):
    """A CTQ with a corner inside the cloud (a stall threshold): no cubic follows it."""

    def _predict(self, X, return_std):
        Y, S = super()._predict(X, return_std)
        t = X[:, SPACE.names.index("motor_coulomb_torque")]
        Y[:, 0] += 40.0 * np.abs(t - 0.92)
        return Y, S


def test_the_response_surface_is_used_only_where_it_follows_the_model():
    tf = _normal_only()
    smooth = surface.ResponseSurface(Linear(0.1), tf, SPACE, CENTER)
    assert smooth.ok and smooth.check[CTQS[0]]["ratio"] < 1e-6
    kink = surface.ResponseSurface(Kink(0.1), tf, SPACE, CENTER)
    assert not kink.ok and kink.check[CTQS[0]]["ratio"] > surface.SURFACE_TOL
    X = sampling.units(tf, SPACE, CENTER, 3000, seed=4)
    P, _ = surface.predict(Kink(0.1), X, kink)          # refused: the model itself answers
    np.testing.assert_array_equal(P[CTQS[0]], Kink(0.1).predict(X)[CTQS[0]])


def test_the_predictive_ks_distance_counts_the_models_spread():
    """Units whose CTQ is a mean plus a noise of sd 2 that the model states: the means'
    sample is off by the noise (N(0, 1) against N(0, 5): KS 0.184), the predictive law
    is not."""
    rng = np.random.default_rng(8)
    mean = rng.normal(10.0, 1.0, 2000)
    y = mean + rng.normal(0.0, 2.0, 2000)
    from scipy.stats import ks_2samp
    assert ks_2samp(y, mean).statistic > 0.1
    assert full_model.ks_mixture(y, mean, np.full(2000, 2.0)) < 1.36 / math.sqrt(2000)


def test_a_local_correction_learns_what_the_model_misses_inside_the_cloud():
    """The 'full model' is the stand-in plus a wiggle in the friction (1 psi, period
    1 sd) that the stand-in lacks; 300 labelled units of the cloud correct 95 % of the
    new units inside their range to 1/50 of it (the rest sit in the tails' gaps), and
    the corrected band holds about 95 % of what is left, beyond that range too."""
    from pipelines.design.tolerance_local import LocalCorrection
    tf = _normal_only()
    base = Linear(0.1)

    def full(X):
        P = base.predict(X)
        w = np.sin(2 * np.pi * (X.motor_coulomb_torque - 0.92) / (1.0 * 0.046)).to_numpy()
        P[CTQS[0]] += w
        P["status"] = "ok"
        return pd.concat([X.reset_index(drop=True), P.reset_index(drop=True)], axis=1)

    train = full(sampling.units(tf, SPACE, CENTER, 300, seed=11))
    lc = LocalCorrection(base, tf, CENTER, train)
    Xn = sampling.units(tf, SPACE, CENTER, 2000, seed=12)
    truth = full(Xn)[CTQS[0]].to_numpy()
    raw = base.predict(Xn)[CTQS[0]].to_numpy()
    P = lc.predict(Xn, return_std=True)
    err = truth - P[CTQS[0]].to_numpy()
    assert np.sqrt(np.mean((truth - raw) ** 2)) > 0.6          # the wiggle, sd 0.71
    t = Xn.motor_coulomb_torque
    inside = ((t > train.motor_coulomb_torque.min()) & (t < train.motor_coulomb_torque.max()))
    assert inside.mean() > 0.99 and np.quantile(np.abs(err[inside]), 0.95) < 0.02
    # beyond the labelled units the correction knows nothing: its band widens there
    cover = np.mean(np.abs(err) <= 1.959963984540054 * P[f"{CTQS[0]}_std"].to_numpy())
    assert 0.9 <= cover <= 0.995


def test_a_ks_distance_counts_against_the_surrogate_only_beyond_its_sampling_noise():
    r = {"ks": 0.2}
    assert not full_model.surrogate_is_off({"n_ok": 20, "ctqs": {CTQS[0]: r}})      # crit 0.30
    assert full_model.surrogate_is_off({"n_ok": 500, "ctqs": {CTQS[0]: r}})         # crit 0.061
    assert not full_model.surrogate_is_off({"n_ok": 500, "ctqs": {CTQS[0]: {"ks": 0.05}}})
