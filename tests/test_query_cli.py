"""``hst query`` / ``hst optimize`` / ``hst sensitivity`` and the Python API behind them."""
import json

import numpy as np
import pandas as pd
import pytest

from helpers import champion_name, load_local, run_hst

CTQS = ["neutral_pressure_fn_psi", "neutral_pressure_rn_psi", "starting_torque_nm",
        "torque_ripple_pct"]


def space_of(job) -> dict:
    m = json.loads((job["dataset"] / "_manifest.json").read_text())
    return {p["name"]: p for p in m["space"]}


def nominal_frame(space: dict, **values) -> pd.DataFrame:
    d = {k: p["nominal"] for k, p in space.items()}
    d.update(values)
    return pd.DataFrame([d], columns=list(space))


def test_point_query_of_the_champion_is_its_prediction_with_uncertainty(job):
    rc, out, err = run_hst(["query", "--tracking-uri", job["uri"], "--model", "champion",
                            "--set", "pump_speed_rpm=1400", "--set",
                            "load_pressure_psi=1300", "--json"])
    assert rc == 0, err
    res = json.loads(out)
    model = load_local(job, champion_name(job))
    X = nominal_frame(space_of(job), pump_speed_rpm=1400.0, load_pressure_psi=1300.0)
    P = model.predict(X, return_std=model.supports_std)
    for c in CTQS:
        assert res["ctqs"][c]["value"] == pytest.approx(float(P[c].iloc[0]), rel=1e-12)
        if model.supports_std:
            assert res["ctqs"][c]["std"] == pytest.approx(float(P[f"{c}_std"].iloc[0]),
                                                          rel=1e-9)
    assert res["version"] == job["state"]["versions"][champion_name(job)]


def test_point_query_of_a_saved_model_directory(job):
    rc, out, _ = run_hst(["query", "--model", str(job["models"] / "rom"), "--set",
                          "viscosity=0.03", "--json"])
    assert rc == 0
    res = json.loads(out)
    P = load_local(job, "rom").predict(nominal_frame(space_of(job), viscosity=0.03))
    assert res["ctqs"]["starting_torque_nm"]["value"] == pytest.approx(
        float(P["starting_torque_nm"].iloc[0]), rel=1e-12)
    assert res["ctqs"]["starting_torque_nm"]["std"] is None      # the ROM gives none


@pytest.mark.parametrize("setting, needles", [
    ("pump_speed_rpm=5000", ["pump_speed_rpm", "5000", "[{lo:g}, {hi:g}]", "rpm"]),
    ("pump_speed_rpm=fast", ["pump_speed_rpm", "'fast'", "not a number", "[{lo:g}, {hi:g}]"]),
    ("no_such_parameter=1", ["no_such_parameter", "unknown design parameter"]),
    ("pump_speed_rpm", ["pump_speed_rpm", "NAME=VALUE"]),
])
def test_bad_query_input_is_exit_2_with_parameter_value_and_range(job, setting, needles):
    p = space_of(job)["pump_speed_rpm"]
    rc, out, err = run_hst(["query", "--model", str(job["models"] / "gp"), "--set", setting])
    assert rc == 2 and out == ""
    assert "Traceback" not in err and err.startswith("hst: error:")
    for n in needles:
        assert n.format(lo=p["lo"], hi=p["hi"]) in err, (n, err)


def test_grid_query_writes_every_designs_prediction(job, tmp_path):
    space = space_of(job)
    rng = np.random.default_rng(5)
    grid = pd.DataFrame({"pump_speed_rpm": rng.uniform(space["pump_speed_rpm"]["lo"],
                                                       space["pump_speed_rpm"]["hi"], 7),
                         "viscosity": rng.uniform(space["viscosity"]["lo"],
                                                  space["viscosity"]["hi"], 7),
                         "label": [f"d{i}" for i in range(7)]})
    grid.to_csv(tmp_path / "designs.csv", index=False)
    out = tmp_path / "results.parquet"
    rc, _, err = run_hst(["query", "--model", str(job["models"] / "mlp"), "--grid",
                          str(tmp_path / "designs.csv"), "--out", str(out)])
    assert rc == 0, err
    res = pd.read_parquet(out)
    assert len(res) == 7 and list(res["label"]) == list(grid["label"])
    X = pd.concat([nominal_frame(space, pump_speed_rpm=a, viscosity=b)
                   for a, b in zip(grid.pump_speed_rpm, grid.viscosity)], ignore_index=True)
    P = load_local(job, "mlp").predict(X)
    np.testing.assert_allclose(res[CTQS].to_numpy(), P[CTQS].to_numpy(), rtol=1e-12)
    assert {f"{c}_std" for c in CTQS} <= set(res.columns)
    # a row outside the space: exit 2, naming the row, parameter and range
    grid.loc[3, "viscosity"] = 1.0
    grid.to_csv(tmp_path / "bad.csv", index=False)
    rc, _, err = run_hst(["query", "--model", str(job["models"] / "mlp"), "--grid",
                          str(tmp_path / "bad.csv"), "--out", str(tmp_path / "x.parquet")])
    assert rc == 2 and "row 3" in err and "viscosity = 1" in err and "Traceback" not in err


def test_optimize_on_the_surrogate_then_checks_with_the_full_model(job):
    space = space_of(job)
    model = load_local(job, "gp")
    rc, out, err = run_hst(["optimize", "--model", str(job["models"] / "gp"), "--minimize",
                            "torque_ripple_pct", "--constraint", "starting_torque_nm>=150",
                            "--fix", "pump_speed_rpm=1500", "--fix", "load_pressure_psi=1000",
                            "--maxiter", "60", "--json"])
    assert rc == 0, err
    res = json.loads(out)
    x = res["design"]
    assert x["pump_speed_rpm"] == 1500 and x["load_pressure_psi"] == 1000
    for k, p in space.items():
        assert p["lo"] - 1e-12 <= x[k] <= p["hi"] + 1e-12
    # the reported surrogate numbers are the model's at that design
    P = model.predict(pd.DataFrame([x]))
    assert res["surrogate"]["torque_ripple_pct"] == pytest.approx(
        float(P["torque_ripple_pct"].iloc[0]), rel=1e-9)
    assert res["surrogate"]["starting_torque_nm"] >= 150 - 1e-6
    # no feasible random design of the same slice does better on the surrogate
    rng = np.random.default_rng(0)
    R = pd.DataFrame({k: rng.uniform(p["lo"], p["hi"], 2000) for k, p in space.items()})
    R["pump_speed_rpm"], R["load_pressure_psi"] = 1500.0, 1000.0
    Q = model.predict(R)
    feasible = Q[Q.starting_torque_nm >= 150]
    if len(feasible):
        assert res["surrogate"]["torque_ripple_pct"] <= feasible.torque_ripple_pct.min() + 1e-9
    # the full model ran at the optimum and both numbers are reported
    full = res["full_model"]
    if full["status"] == "ok":
        for c in CTQS:
            assert res["difference"][c] == pytest.approx(full[c] - res["surrogate"][c])
        assert isinstance(res["feasible_full_model"], bool)
    else:
        assert full["error"]


def test_bad_optimize_input_is_exit_2(job):
    rc, _, err = run_hst(["optimize", "--model", str(job["models"] / "gp"), "--minimize",
                          "torque_ripple_pct", "--constraint", "stiffness<=3"])
    assert rc == 2 and "stiffness" in err and "is not a CTQ" in err
    rc, _, err = run_hst(["optimize", "--model", str(job["models"] / "gp"), "--minimize",
                          "torque_ripple_pct", "--fix", "viscosity=9"])
    assert rc == 2 and "viscosity = 9" in err and "allowed" in err


def test_sensitivity_indices_and_bar_chart(job, tmp_path):
    from pipelines.design import queries
    png = tmp_path / "sobol.png"
    rc, out, err = run_hst(["sensitivity", "--model", str(job["models"] / "gp"), "--n", "256",
                            "--plot", str(png), "--json"])
    assert rc == 0, err
    res = json.loads(out)
    space = space_of(job)
    t = pd.DataFrame(res["indices"])
    assert len(t) == 4 * len(space) and png.stat().st_size > 5000
    assert res["n_designs"] == 256 * (len(space) + 2)
    # the top parameter's first-order index agrees with a direct estimate of
    # Var(E[Y | x_i]) / Var(Y) from binned random designs
    model = load_local(job, "gp")
    top = t[t.ctq == "starting_torque_nm"].sort_values("ST").iloc[-1]
    from pipelines.jobs.evaluation import uniform_designs
    X = uniform_designs(model.space_, 20000, seed=3)
    y = model.predict(X)["starting_torque_nm"].to_numpy()
    u = model.space_.to_unit(X[list(model.space_.names)].to_numpy())
    j = list(model.space_.names).index(top.parameter)
    bins = np.minimum((u[:, j] * 20).astype(int), 19)
    means = np.array([y[bins == b].mean() for b in range(20)])
    s1 = means.var() / y.var()
    assert top.S1 == pytest.approx(s1, abs=0.12)
    assert (t.ST >= -0.05).all() and (t.S1 <= 1.1).all()
    # the Python API gives the same table
    api = queries.sensitivity(queries.load(str(job["models"] / "gp")), n=256)
    np.testing.assert_allclose(api.sort_values(["ctq", "parameter"]).ST.to_numpy(),
                               t.sort_values(["ctq", "parameter"]).ST.to_numpy(), rtol=1e-12)
