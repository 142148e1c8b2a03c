"""The accuracy report of the main job: its tables are the data's, recomputed here.

Metrics are recomputed with scikit-learn from the data set's parquet files, the split
file and the saved models; the spot check's full-model numbers are recomputed with
``highfid`` itself.
"""
import io
import json
import math

import numpy as np
import pandas as pd
import pytest
from sklearn.metrics import mean_absolute_error, mean_squared_error, r2_score

from helpers import load_local
from surrogate.peer import PEER_NAME, SklearnGP
from surrogate.registry import DEFAULT_MODELS

CTQS = ["neutral_pressure_fn_psi", "neutral_pressure_rn_psi", "starting_torque_nm",
        "torque_ripple_pct"]
MAIN = "Held-out accuracy: models x CTQs"


def md_table(job, title):
    from helpers import markdown_table
    return markdown_table((job["report"] / "report.md").read_text(), title)


def dataset_rows(job):
    files = sorted(job["dataset"].glob("batch-*.parquet"))
    return pd.concat([pd.read_parquet(f) for f in files], ignore_index=True)


def close(cell: str, value: float, r2: bool = False) -> bool:
    """A report cell (R^2 to 4 decimals, others to 4 significant digits) shows value."""
    shown = float(cell)
    if r2:
        return abs(shown - value) <= 5.1e-5
    return abs(shown - value) <= 5.1e-4 * abs(value) + 1e-12


def model_of(job, name):
    """The saved model ``name``; the peer, which is scored and not saved, fitted afresh on
    the training designs of the split (its fit is seeded, so it is the report's)."""
    if name != PEER_NAME:
        return load_local(job, name)
    from pipelines.jobs.evaluation import load_split_data
    data = load_split_data(str(job["dataset"]), str(job["models"]))
    return SklearnGP().fit(data.train.X, data.train.Y, space=data.ds.space)


def heldout(job):
    split = json.loads((job["models"] / "split.json").read_text())
    rows = dataset_rows(job)
    rows = rows[rows.status == "ok"]
    test = rows[rows.sample_id.isin(split["test_ids"])].reset_index(drop=True)
    assert len(test) == len(split["test_ids"]) >= 2
    return test


def test_main_table_equals_metrics_recomputed_from_the_data(job):
    headers, rows = md_table(job, MAIN)
    assert headers[:9] == ["model", "CTQ", "unit", "n", "R^2", "RMSE", "MAE", "max abs err",
                           "RMSE/sd"]
    test = heldout(job)
    models = sorted({r[0] for r in rows})
    assert models == sorted([*DEFAULT_MODELS, "champion", PEER_NAME])
    assert len(rows) == 4 * len(models)
    for model_name in models:
        model = model_of(job, model_name)
        X = test[list(model.space_.names)]
        P = model.predict(X)
        for c in CTQS:
            (r,) = [r for r in rows if r[0] == model_name and r[1] == c]
            y, p = test[c].to_numpy(), P[c].to_numpy()
            assert int(r[3]) == len(y)
            assert close(r[4], r2_score(y, p), r2=True), (model_name, c, r[4])
            rmse = math.sqrt(mean_squared_error(y, p))
            assert close(r[5], rmse), (model_name, c, "rmse", r[5], rmse)
            assert close(r[6], mean_absolute_error(y, p)), (model_name, c, "mae")
            assert close(r[7], float(np.max(np.abs(y - p)))), (model_name, c, "max")
            assert close(r[8], rmse / float(np.std(y))), (model_name, c, "nrmse")


def test_spot_check_designs_are_new_and_inside_the_space(job):
    rep = json.loads((job["report"] / "report.json").read_text())
    m = json.loads((job["dataset"] / "_manifest.json").read_text())
    designs = pd.DataFrame(rep["spot_check"]["designs"])
    assert len(designs) == 2
    rows = dataset_rows(job)
    assert not set(designs.sample_id) & set(rows.sample_id)
    names = [p["name"] for p in m["space"]]
    for p in m["space"]:
        assert designs[p["name"]].between(p["lo"], p["hi"]).all(), p["name"]
    # no spot design repeats a data-set design (not even under another id)
    have = rows[names].to_numpy()
    for v in designs[names].to_numpy():
        assert not np.any(np.all(np.isclose(have, v, rtol=1e-12, atol=0), axis=1))


@pytest.mark.slow
def test_spot_check_numbers_are_the_full_models(job):
    """One spot design run again through highfid gives the report's CTQs."""
    import highfid
    rep = json.loads((job["report"] / "report.json").read_text())
    m = json.loads((job["dataset"] / "_manifest.json").read_text())
    res = pd.DataFrame(rep["spot_check"]["results"])
    designs = pd.DataFrame(rep["spot_check"]["designs"])
    ok = res[res.status == "ok"]
    if ok.empty:
        pytest.skip("no spot design ran through the full model")
    sid = ok.sample_id.iloc[0]
    d = designs[designs.sample_id == sid].iloc[0]
    changes = {p["name"]: float(d[p["name"]]) for p in m["space"]}
    for r in m["derived"]:
        changes[r["name"]] = r["factor"] * changes[r["source"]]
    prm = highfid.Params(m["base_params"]).replace(**changes)
    ctq = highfid.evaluate_ctqs(prm, highfid.SolverSettings(**m["solver_settings"]))
    row = ok[ok.sample_id == sid].iloc[0]
    for c in CTQS:
        assert row[c] == pytest.approx(ctq[c], rel=1e-9), c


def test_spot_check_table_scores_every_model_on_those_designs(job):
    rep = json.loads((job["report"] / "report.json").read_text())
    res = pd.DataFrame(rep["spot_check"]["results"])
    designs = pd.DataFrame(rep["spot_check"]["designs"])
    ok = res[res.status == "ok"].merge(designs, on="sample_id")
    if ok.empty:
        pytest.skip("no spot design ran through the full model")
    headers, rows = md_table(job, "Spot check: new designs, full model against every model")
    assert {r[0] for r in rows} == {*DEFAULT_MODELS, "champion"}
    for r in rows:
        model = load_local(job, r[0])
        P = model.predict(ok[list(model.space_.names)])
        y, p = ok[r[1]].to_numpy(float), P[r[1]].to_numpy()
        assert int(r[3]) == len(ok)
        assert close(r[5], math.sqrt(mean_squared_error(y, p)))
        assert close(r[7], float(np.max(np.abs(y - p))))


def test_test_data_table_holds_both_speeds_for_the_full_model_and_every_model(job):
    from highfid import published
    tests = pd.read_csv(io.StringIO(published.strip_comments(
        published.read_text(published.NEUTRAL_PRESSURE_TESTS))[1]))
    headers, rows = md_table(job, "Paper's test data (table 4)")
    sources = [r[0] for r in rows]
    assert sources.count("full model") == len(tests) == 2
    m = json.loads((job["dataset"] / "_manifest.json").read_text())
    base = m["base_params"]
    for r in rows:
        case = tests[tests.case == int(r[1])].iloc[0]
        assert float(r[2]) == case.pump_speed_rpm and float(r[4]) == case.test_avg_psi
        fn, fn_err = float(r[5]), float(r[6])
        assert fn_err == pytest.approx(100 * (fn / case.test_avg_psi - 1), abs=0.02)
        if r[0] == "full model":
            continue
        model = model_of(job, r[0])
        x = {n: base[n] for n in model.space_.names}
        x.update(pump_speed_rpm=case.pump_speed_rpm, load_pressure_psi=case.load_pressure_psi)
        p = model.predict(pd.DataFrame([x]), extrapolate=True)
        assert close(r[5], float(p["neutral_pressure_fn_psi"].iloc[0]))
        assert close(r[7], float(p["neutral_pressure_rn_psi"].iloc[0]))
        spaces = {d.name: d for d in model.space_.dims}
        outside = [n for n, v in x.items() if not spaces[n].lo <= v <= spaces[n].hi]
        assert r[9] == (", ".join(outside) if outside else "no")


def test_report_names_its_data_set_models_and_commits(job):
    import subprocess
    md = (job["report"] / "report.md").read_text()
    m = json.loads((job["dataset"] / "_manifest.json").read_text())
    assert str(job["dataset"].resolve()) in md
    assert m["git_commit"] in md
    head = subprocess.run(["git", "rev-parse", "HEAD"], capture_output=True, text=True,
                          cwd=str(__import__("pathlib").Path(__file__).parent)).stdout.strip()
    assert head in md
    for name, run_id in job["state"]["runs"].items():
        assert f"model `{name}`" in md and run_id in md
    html = (job["report"] / "report.html").read_text()
    assert html.count("<table") >= 5
    assert html.count('src="data:image/png;base64,') >= 4 * 2 + 1   # parity, residuals, errors
    for name in DEFAULT_MODELS:
        assert (job["report"] / "plots" / f"parity_{name}.png").stat().st_size > 5000


def test_accuracy_table_shows_the_r2_ceiling_when_the_label_noise_is_known():
    from pipelines.reports.accuracy import metric_rows
    t = pd.DataFrame([dict(model="mlp", ctq="neutral_pressure_fn_psi", n=200, r2=0.68,
                           rmse=3.8, mae=2.0, max_error=19.0, nrmse=0.57, r2_ceiling=0.9266)])
    headers, rows = metric_rows(t)
    assert headers[-1] == "R^2 ceiling" and rows[0][-1] == "0.9266"
    headers, rows = metric_rows(t.drop(columns="r2_ceiling"))
    assert "R^2 ceiling" not in headers and len(rows[0]) == len(headers)
