"""The main job (``hst run``): a small real pipeline, end to end, on a SQLite store.

The session fixture ``job`` runs ``hst run`` once: 16 real high-fidelity designs on a
local Dask cluster of 2 workers, every model trained with small hyper-parameters,
MLflow on a SQLite store in tmp, a 2-design spot check and the report. The tracking,
report, query and serving tests read what it made (the ``job`` fixture of ``conftest.py``).
"""
import json
import os


from pipelines.cli.main import main

from helpers import N_DESIGNS, run_hst


def test_the_job_prints_the_report_the_ui_and_the_main_table(job):
    out = job["stdout"]
    html = job["report"] / "report.html"
    assert html.is_file() and (job["report"] / "report.md").is_file()
    assert f"report:    {html.resolve()}" in out
    assert f"MLflow UI: mlflow ui --backend-store-uri {job['uri']}" in out
    champion = os.path.abspath(job["models"] / "champion")
    assert f"explore --model {champion} " in out and os.path.isfile(f"{champion}/model.json")
    # the main table: one line per model and CTQ
    lines = [ln for ln in out.splitlines() if ln.strip().startswith(("rom ", "mlp ", "gp ",
                                                                    "hybrid "))]
    assert len(lines) == 4 * 4


def test_the_data_set_is_real_and_complete(job):
    import pandas as pd
    m = json.loads((job["dataset"] / "_manifest.json").read_text())
    rows = pd.concat([pd.read_parquet(p) for p in sorted(job["dataset"].glob("batch-*.parquet"))])
    assert rows["sample_id"].is_unique
    # `--n N`: N designs in all, of which a boundary test set of 20 % (issue 35)
    assert len(rows) == N_DESIGNS == m["n_designs"] + m["n_boundary_test"]
    edge = {b["batch"] for b in m["batches"] if b["sampling"].get("role") == "test"}
    assert m["n_boundary_test"] == round(0.2 * N_DESIGNS) == rows.batch.isin(edge).sum()
    rows = rows[~rows.batch.isin(edge)]
    ok = rows[rows.status == "ok"]
    assert len(ok) >= 6, f"only {len(ok)} of {N_DESIGNS} designs ran through the full model"
    assert (ok["wall_s"] > 0.1).all()          # each one a real simulation


def test_a_second_run_reuses_everything(job):
    from mlflow import MlflowClient
    client = MlflowClient(job["uri"])
    exp = client.get_experiment_by_name("hst-surrogate")
    before = len(client.search_runs([exp.experiment_id], max_results=1000))
    files = {p: p.stat().st_mtime for p in job["dataset"].glob("batch-*.parquet")}
    rc, out, _ = run_hst(job["argv"])
    assert rc == 0 and "nothing changed" in out
    assert len(client.search_runs([exp.experiment_id], max_results=1000)) == before
    assert {p: p.stat().st_mtime for p in job["dataset"].glob("batch-*.parquet")} == files
    m = json.loads((job["dataset"] / "_manifest.json").read_text())
    assert m["n_designs"] + m["n_boundary_test"] == N_DESIGNS


def test_bad_options_are_usage_errors(tmp_path, capsys):
    assert main(["run", "--root", str(tmp_path), "--n", "3"]) == 2
    err = capsys.readouterr().err
    assert "--n = 3" in err and "[8, 100000]" in err and "Traceback" not in err
    assert main(["run", "--root", str(tmp_path), "--tracking-uri", str(tmp_path / "mlruns")]) == 2
    err = capsys.readouterr().err
    assert "file store" in err and "sqlite:///" in err
    assert not (tmp_path / "dataset").exists()


