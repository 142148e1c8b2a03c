"""The learning curves of the main job's report (issue 37, item 4): every model refitted on
nested subsets of its training designs, scored inside and on the boundary, with its CPU."""
import json

import numpy as np


def curve(job):
    return json.loads((job["report"] / "report.json").read_text())["learning_curve"]


def test_every_model_has_a_curve_inside_and_on_the_boundary_with_its_cpu(job):
    rows = curve(job)
    split = json.loads((job["models"] / "split.json").read_text())
    models = {r["model"] for r in rows}
    assert {"rom", "gp", "hybrid", "mlp"} <= models and "champion" not in models
    for name in models:
        mine = [r for r in rows if r["model"] == name]
        assert {r["set"] for r in mine} == {"interior", "boundary"}
        sizes = sorted({r["n_train"] for r in mine})
        assert len(sizes) >= 2 and sizes[-1] == split["n_train"], (name, sizes)
        assert all(r["cpu_s"] > 0 for r in mine)


def test_the_point_on_every_training_design_is_the_saved_model_itself(job):
    """The refit on all training designs, with the same hyper-parameters and seed, is the
    model the job saved: its R^2 inside is the one the report scores the saved model at."""
    report = json.loads((job["report"] / "report.json").read_text())
    n_train = json.loads((job["models"] / "split.json").read_text())["n_train"]
    saved = {(r["model"], r["ctq"]): r["r2"] for r in report["heldout_metrics"]}
    for name in ("rom", "gp", "hybrid"):
        full = [r for r in curve(job) if r["model"] == name and r["set"] == "interior"
                and r["n_train"] == n_train]
        assert len(full) == 4
        for r in full:
            assert np.isclose(r["r2"], saved[(name, r["ctq"])], atol=1e-9), (name, r["ctq"])


def test_the_report_draws_them(job):
    html = (job["report"] / "report.html").read_text()
    assert "learning curves" in html
    assert (job["report"] / "plots" / "learning_curve.png").stat().st_size > 10_000


def test_a_test_set_too_small_for_r2_draws_a_note_not_an_error(tmp_path):
    """R^2 is undefined on a test set of one design (an adaptive pipeline's early runs): the
    figure marks those panels and draws the rest, where it once stopped the whole
    pipeline run on matplotlib's "cannot be log-scaled"."""
    import pandas as pd

    from pipelines.reports.learning import learning_plot
    from surrogate.data import CTQS
    rows = [{"model": "gp", "n_train": k, "set": s, "ctq": c,
             "r2": float("nan") if s == "interior" or c == CTQS[0] else 0.9 + k / 1000,
             "rmse": 0.1, "cpu_s": 0.5 * k}
            for k in (4, 8) for s in ("interior", "boundary") for c in CTQS]
    path = learning_plot(pd.DataFrame(rows), ["gp"], tmp_path / "lc.png")
    assert path is not None and path.stat().st_size > 0
