"""The accuracy report: every model against the full model and the paper's test data.

``write_report(evaluation, DIR)`` writes ``DIR/report.md`` and ``DIR/report.html`` (the
same content; the HTML embeds its figures, so it stands alone as an MLflow artifact),
``DIR/report.json`` (the tables as records) and ``DIR/plots/*.png``:

* the models x CTQs table on the held-out high-fidelity designs (R^2, RMSE, MAE,
  max |error|, RMSE over the CTQ's spread);
* the spot check: the full model at K new designs inside the space and absent from the
  data set, and every model scored on them;
* the paper's test data (table 4, both pump speeds): test, full model, every model;
* prediction time and speed-up over the full model;
* parity plots, error distributions and learning curves;
* what it was made from: the data set (path, digest, manifest), the models (MLflow
  runs and registry versions) and the commits.

The numbers come from ``pipelines.jobs.evaluation.Evaluation``; nothing here computes a metric.
"""
from __future__ import annotations

import base64
import datetime as _dt
import html
import json
import os
from pathlib import Path

import numpy as np
import pandas as pd

from pipelines.reports import history
from pipelines.reports.learning import learning_plot
from pipelines.reports.summary import SUMMARY_TEXT, band_share
from highfid.ctq import CTQ_UNITS
from pipelines.reports.tables import MAIN_COLUMNS, _html_table, _md_table, fmt  # noqa: F401
from surrogate.jsonable import write_json


def _apart(r) -> str:
    """The runner-up cell of a chosen row of the champion's choice table."""
    if not r.get("chosen") or r.get("runner_up") is None or \
            (isinstance(r.get("p"), float) and not np.isfinite(r["p"])):
        return ""
    told = "yes" if r["told_apart"] else "no"
    return f"{told}: {r['runner_up']} (p {r['p']:.3f})"


def main_table(ev) -> pd.DataFrame:
    t = ev.metrics.copy()
    t["unit"] = t["ctq"].map(CTQ_UNITS)
    return t[MAIN_COLUMNS + (["coverage95"] if "coverage95" in t else [])
             + (["r2_ceiling"] if "r2_ceiling" in t else [])]


def metric_rows(t: pd.DataFrame) -> tuple[list[str], list[list[str]]]:
    headers = ["model", "CTQ", "unit", "n", "R^2", "RMSE", "MAE", "max abs err", "RMSE/sd"]
    rows = [[r.model, r.ctq, CTQ_UNITS.get(r.ctq, ""), fmt(int(r.n)), fmt(r.r2, "r2"),
             fmt(r.rmse), fmt(r.mae), fmt(r.max_error), fmt(r.nrmse)]
            for r in t.itertuples()]
    if "coverage95" in t and np.isfinite(t["coverage95"].to_numpy(float)).any():
        headers.append("inside the 95% band (95% CP interval)")
        for row, v, n in zip(rows, t["coverage95"], t["n"]):
            row.append(band_share(v, n).text if np.isfinite(v) else "-")
    if "r2_ceiling" in t:    # hst report --repeat: the R^2 the label noise allows
        headers.append("R^2 ceiling")
        for row, v in zip(rows, t["r2_ceiling"]):
            row.append(fmt(v, "r2"))
    return headers, rows


def table4_report_rows(t: pd.DataFrame) -> tuple[list[str], list[list[str]]]:
    headers = ["source", "case", "pump speed [rpm]", "load [psi]", "test avg [psi]",
               "F-to-N [psi]", "F-to-N error [%]", "R-to-N [psi]", "R-to-N error [%]",
               "extrapolated in"]
    rows = []
    for r in t.itertuples():
        where = getattr(r, "outside", "") or ""
        if r.model == "full model" and getattr(r, "error", None) and isinstance(r.error, str):
            where = f"failed: {r.error[:120]}"
        rows.append([r.model, fmt(int(r.case)), fmt(r.pump_speed_rpm), fmt(r.load_pressure_psi),
                     fmt(r.test_avg_psi), fmt(r.fn_psi), fmt(r.fn_error_pct, "pct"),
                     fmt(r.rn_psi), fmt(r.rn_error_pct, "pct"),
                     where if (where or r.model == "full model") else "no"])
    return headers, rows


def timing_rows(t: pd.DataFrame) -> tuple[list[str], list[list[str]]]:
    headers = ["model", "fit [s]", "predict [us/design, batch of 1024]",
               "one design [ms]", "full model [s/design]", "speed-up"]
    rows = [[r.model, fmt(r.fit_s), fmt(r.predict_us_per_design), fmt(r.predict_ms_one_design),
             fmt(r.full_model_s_per_design), fmt(r.speedup)] for r in t.itertuples()]
    return headers, rows


# --- plots -----------------------------------------------------------------------------------------
def _plt():
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    return plt


def _ctqs():
    from surrogate.data import CTQS
    return CTQS


def _ctq_figure(height: float):
    """A figure with one panel per CTQ: (plt, fig, [(axis, ctq), ...])."""
    plt = _plt()
    C = _ctqs()
    fig, axes = plt.subplots(1, len(C), figsize=(4.2 * len(C), height))
    return plt, fig, list(zip(axes, C))


def _save(plt, fig, title: str, path: Path) -> Path:
    fig.suptitle(title)
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)
    return path


def parity_plot(ev, name: str, path: Path) -> Path:
    """Predicted against full-model CTQs: held-out designs (and spot-check designs)."""
    plt, fig, panels = _ctq_figure(4.0)
    P = ev.predictions[name]
    sp = ev.spot
    for ax, c in panels:
        y, p = ev.heldout[c].to_numpy(float), P[c].to_numpy(float)
        err = P[f"{c}_std"].to_numpy(float) if f"{c}_std" in P else None
        ax.errorbar(y, p, yerr=err, fmt="o", ms=4, alpha=0.8, label="held out",
                    elinewidth=0.8)
        vals = [y, p]
        if sp is not None and name in sp.predictions:
            ys = sp.ok[c].to_numpy(float)
            ps = sp.predictions[name][c].to_numpy(float)
            ax.plot(ys, ps, "^", color="tab:orange", ms=6, label="spot check")
            vals += [ys, ps]
        allv = np.concatenate(vals)
        lo, hi = float(np.nanmin(allv)), float(np.nanmax(allv))
        pad = 0.05 * (hi - lo or 1.0)
        ax.plot([lo - pad, hi + pad], [lo - pad, hi + pad], "k-", lw=0.8)
        r2 = ev.metrics[(ev.metrics.model == name) & (ev.metrics.ctq == c)]["r2"].iloc[0]
        ax.set_title(f"{c}\nheld-out R^2 = {fmt(r2, 'r2')}", fontsize=9)
        ax.set_xlabel(f"full model [{CTQ_UNITS[c]}]")
        ax.set_ylabel(f"{name} [{CTQ_UNITS[c]}]")
        ax.legend(fontsize=7)
    return _save(plt, fig, f"parity: {name}", path)


def residual_plot(ev, name: str, path: Path) -> Path:
    """Histogram of prediction errors (model - full model) per CTQ."""
    plt, fig, panels = _ctq_figure(3.4)
    P = ev.predictions[name]
    for ax, c in panels:
        r = P[c].to_numpy(float) - ev.heldout[c].to_numpy(float)
        ax.hist(r, bins=max(5, min(30, len(r))), alpha=0.8, label="held out")
        if ev.spot is not None and name in ev.spot.predictions:
            rs = ev.spot.predictions[name][c].to_numpy(float) - ev.spot.ok[c].to_numpy(float)
            ax.hist(rs, bins=max(3, min(20, len(rs))), alpha=0.7, color="tab:orange",
                    label="spot check")
        ax.axvline(0.0, color="k", lw=0.8)
        ax.set_title(c, fontsize=9)
        ax.set_xlabel(f"error [{CTQ_UNITS[c]}]")
        ax.legend(fontsize=7)
    return _save(plt, fig, f"error distribution: {name}", path)


def errors_plot(ev, path: Path) -> Path:
    """Error distributions of every model, per CTQ (held-out designs), as box plots."""
    names = list(ev.predictions)
    plt, fig, panels = _ctq_figure(3.6)
    for ax, c in panels:
        data = [ev.predictions[n][c].to_numpy(float) - ev.heldout[c].to_numpy(float)
                for n in names]
        ax.boxplot(data)
        ax.set_xticks(range(1, len(names) + 1), names)
        ax.axhline(0.0, color="k", lw=0.8)
        ax.set_title(c, fontsize=9)
        ax.set_ylabel(f"model - full model [{CTQ_UNITS[c]}]")
    return _save(plt, fig, "error distributions on the held-out designs", path)


def model_plots(ev, name: str, plots_dir: Path) -> list[Path]:
    """The per-model figures (parity, residuals, learning curve) into ``plots_dir``."""
    plots_dir = Path(plots_dir)
    plots_dir.mkdir(parents=True, exist_ok=True)
    out = [parity_plot(ev, name, plots_dir / f"parity_{name}.png"),
           residual_plot(ev, name, plots_dir / f"residuals_{name}.png")]
    lc = learning_plot(ev.learning, [name], plots_dir / f"learning_curve_{name}.png")
    if lc is not None:
        out.append(lc)
    return out


# --- the report -------------------------------------------------------------------------------
def write_report(ev, out_dir) -> dict:
    """Write report.md, report.html, report.json and plots/ into ``out_dir``."""
    out = Path(out_dir)
    plots = out / "plots"
    plots.mkdir(parents=True, exist_ok=True)
    figs: list[tuple[str, Path]] = []
    for name in ev.predictions:
        for p in model_plots(ev, name, plots):
            figs.append((p.stem.replace("_", " "), p))
    figs.append(("error distributions", errors_plot(ev, plots / "errors.png")))
    lc = learning_plot(ev.learning, list(ev.predictions), plots / "learning_curve.png")
    if lc is not None:
        figs.append(("learning curves", lc))
    grown = history.history_plot(ev.history, list(_ctqs()), plots / "history.png")
    if grown is not None:
        figs.append(("accuracy after each run", grown))
    sections = _sections(ev)
    (out / "report.md").write_text(_markdown(ev, sections, figs, out))
    (out / "report.html").write_text(_html(ev, sections, figs))
    write_json(out / "report.json", _records(ev))
    return {"dir": out, "md": out / "report.md", "html": out / "report.html",
            "json": out / "report.json"}


def _records(ev) -> dict:
    from surrogate.jsonable import frame_records as rec
    d = {"dataset": ev.dataset, "models": ev.models, "peer": ev.peer, "commit": ev.commit,
         "heldout_metrics": rec(main_table(ev)), "table4": rec(ev.all_table4()),
         "boundary_metrics": rec(getattr(ev, "boundary_metrics", None)),
         "champion_choice": rec(getattr(ev, "choice", None)),
         "worst_boundary_designs": rec(getattr(ev, "worst", None)),
         "timing": rec(ev.timing), "learning_curve": rec(ev.learning)}
    if ev.spot is not None:
        d["spot_check"] = {"designs": rec(ev.spot.designs), "results": rec(ev.spot.results),
                           "metrics": rec(ev.spot.metrics), "seed": ev.spot.seed,
                           "batch": ev.spot.batch}
    return d


def _sections(ev) -> list[tuple[str, str, tuple]]:
    """(title, text before the table, (headers, rows)) of each table."""
    C = list(_ctqs())
    d = ev.dataset
    out = [("Held-out accuracy: models x CTQs",
            f"Every model on the same {d.get('n_interior_test', d['n_heldout'])} held-out "
            "high-fidelity designs of the data set (never seen in training"
            + (f"; the other {d['n_calibration']} of the {d['n_heldout']} held out calibrate "
               "the intervals and choose the champion" if d.get("n_calibration") else "")
            + "). RMSE, MAE and max |err| in the CTQ's unit; "
            "RMSE/sd is the RMSE over the spread of the CTQ on these designs (the registry's "
            "score is the mean over the CTQs of the worse of it and the boundary RMSE/sd)."
            + (" R^2 ceiling: 1 - label noise^2 / variance of the CTQ on these designs, "
               "the label noise measured by re-running designs with a halved solver step "
               "(`hst dataset repeat`); no model can beat it."
               if "r2_ceiling" in ev.metrics else ""),
            metric_rows(main_table(ev)))]
    bm = getattr(ev, "boundary_metrics", None)
    if bm is not None:
        out.append(("Boundary accuracy: the faces, edges and corners",
                    f"Every model on the {d.get('n_boundary_test', len(bm) // 4)} designs of the "
                    "data set's boundary test set (each coordinate at a bound with probability "
                    f"{(d.get('boundary') or {}).get('p_bound', 0.6)}, the rest uniform: where "
                    "optimisers end), never trained on. Same scores as above.",
                    metric_rows(bm.assign(unit=bm.ctq.map(CTQ_UNITS)))))
    else:
        out.append(("Boundary accuracy: the faces, edges and corners",
                    "This data set has no boundary test set, so nothing here says how the "
                    "models do on the faces and corners of the space, where optimisers end: "
                    "`hst dataset generate --boundary-test 0.2` adds one.", ([], [])))
    if getattr(ev, "choice", None) is not None and len(ev.choice):
        ch = ev.choice
        sets = [k for k in ("interior", "boundary") if f"{k}_nrmse" in ch]
        headers = ["CTQ", "model", *[f"{k} designs" for k in sets if f"n_{k}" in ch],
                   *[f"{k} R^2" for k in sets], *[f"{k} RMSE/sd" for k in sets],
                   "worse RMSE/sd", "chosen", "runner-up told apart (bootstrap p)"]
        rows = [[r["ctq"], r["model"], *[fmt(int(r[f"n_{k}"])) for k in sets
                                        if f"n_{k}" in ch],
                 *[fmt(r[f"{k}_r2"], "r2") for k in sets],
                 *[fmt(r[f"{k}_nrmse"]) for k in sets], fmt(r["worse"]),
                 "yes" if r["chosen"] else "", _apart(r)] for _, r in ch.iterrows()]
        out.append(("Champion per CTQ: how it was chosen",
                    "The champion answers each CTQ with the model whose worse of the interior "
                    "and boundary RMSE/sd is lowest, on every design that can judge it: the "
                    "training designs out of fold (each predicted by a refit that did not see "
                    "it) and the calibration halves of the held-out and boundary test designs, "
                    "which the tables above leave out. The last column says whether those "
                    "designs tell the choice from the runner-up: the share of paired "
                    "bootstrap resamples in which the runner-up is not worse (told apart "
                    "below 0.05).", (headers, rows)))
    if getattr(ev, "worst", None) is not None and len(ev.worst):
        w = ev.worst[ev.worst.model.isin(["champion"])] if "champion" in set(ev.worst.model) \
            else ev.worst
        headers = ["model", "CTQ", "sample_id", "full model", "predicted", "error", "std",
                   "on the bounds"]
        rows = [[r.model, r.ctq, r.sample_id, fmt(r.full_model), fmt(r.predicted),
                 fmt(r.error), fmt(r.std), r.on_bounds or "(none)"] for r in w.itertuples()]
        out.append(("Worst boundary designs", "The boundary test designs the champion "
                    "misses most per CTQ, and the bounds they sit on (their corner of the "
                    "space: the regime of the full model there).", (headers, rows)))
    if ev.spot is not None:
        sp = ev.spot
        n_ok = len(sp.ok)
        text = (f"The full model was run at {len(sp.designs)} new designs drawn (Latin "
                f"hypercube, seed {sp.seed}) inside the design space and absent from the data "
                f"set; {n_ok} ran through"
                + (f", {len(sp.designs) - n_ok} failed (" + "; ".join(
                    sorted(set(sp.results.loc[sp.results.status != 'ok', 'error'].str.slice(
                        0, 90)))) + ")" if n_ok < len(sp.designs) else "")
                + ". Every model is scored on the ones that ran.")
        if len(sp.metrics):
            out.append(("Spot check: new designs, full model against every model", text,
                        metric_rows(sp.metrics.assign(
                            unit=sp.metrics.ctq.map(CTQ_UNITS)))))
        else:
            out.append(("Spot check: new designs", text, ([], [])))
        headers = ["sample_id", "status", *C]
        rows = [[r["sample_id"], r["status"], *[fmt(r[c]) for c in C]]
                for _, r in sp.results.iterrows()]
        out.append(("Spot-check designs (full model)", "", (headers, rows)))
    t4 = ev.all_table4()
    out.append(("Paper's test data (table 4)",
                "Neutral pressure of the data set's base design at the test's pump speed and "
                "load pressure, against the averaged test value. 'extrapolated in' names "
                "the design parameters of that design that lie outside the space a "
                "surrogate was trained on (its number is then an extrapolation).",
                table4_report_rows(t4)))
    out.append(("Speed", "Prediction time of each model, and its speed-up over one "
                "full-model evaluation of a design (the data set's mean wall time).",
                timing_rows(ev.timing)))
    if len(ev.history) >= 2 or any(history.rule_of(b) != "lhs" for b in ev.batches):
        out.append(("Data set growth: batches and accuracy after each run",
                    "The batches of the data set (space-filling Latin hypercubes, or chosen "
                    "where the model named was least sure), then every evaluated run: the "
                    "best held-out R^2 per CTQ on the same space-filling held-out designs.",
                    history.batch_rows(ev.batches)))
        out.append(("Accuracy after each run", "", history.history_rows(ev.history, C)))
    coef = coefficient_rows(ev.models)
    if coef[1]:
        out.append(("Reduced model: fitted coefficients",
                    "The reduced model's physical coefficients (each group fitted by least "
                    "squares to its CTQs on the training designs), with 95 % intervals from "
                    "the least-squares Jacobian. A coefficient at its bound means the data "
                    "want a value the physics range excludes: the reduced model's "
                    "structure, not its coefficient, is then what is missing.", coef))
    return out


def coefficient_rows(models: dict) -> tuple[list[str], list[list[str]]]:
    headers = ["model", "group", "coefficient", "value", "95 % interval", "at bound"]
    rows = []
    for name, m in models.items():
        for group, rep in (m.get("rom_fit") or {}).items():
            for k, v in rep["coefficients"].items():
                lo, hi = rep.get("ci95", {}).get(k, (float("nan"), float("nan")))
                rows.append([name, group, k, fmt(v), f"[{fmt(lo)}, {fmt(hi)}]",
                             "WARNING: yes" if k in rep.get("at_bound", []) else "no"])
    return headers, rows


def _provenance_lines(ev) -> list[str]:
    d = ev.dataset
    c = ev.commit
    lines = [
        f"data set: `{d['path']}` (mlflow.data digest `{d['digest']}`; {d['n_rows']} designs, "
        f"{d['n_usable']} usable, {d['n_failed']} failed or dropped; {d['n_train']} training / "
        f"{d['n_heldout']} held out; space `{d.get('space_name')}` hash `{d.get('space_hash')}`"
        f", {d['n_parameters']} design parameters, seed {d.get('seed')})",
        f"data set generated at commit `{d.get('git_commit')}`"
        + (" (with local changes)" if d.get("git_dirty") else ""),
        f"report made at commit `{c.get('git_commit')}`"
        + (" (with local changes)" if c.get("git_dirty") else "")
        + f", hst-surrogate {c.get('package_version')}",
    ]
    for name, m in ev.models.items():
        bits = [f"model `{name}` ({m['class']})"]
        if m.get("run_id"):
            bits.append(f"MLflow run `{m['run_id']}`")
        if m.get("version"):
            bits.append(f"registered `hst-surrogate` version {m['version']}"
                        + (" (champion)" if m.get("champion") else ""))
        bits.append("hyper-parameters " + json.dumps(m["params"], default=str))
        lines.append(", ".join(bits))
    return lines


def _summary(ev):
    from pipelines.reports.summary import SUMMARY_TITLE, headline, summarise_ctqs, summary_rows
    rows = summarise_ctqs(ev)
    return SUMMARY_TITLE, headline(rows), summary_rows(rows)


def _markdown(ev, sections, figs, out: Path) -> str:
    when = _dt.datetime.now().isoformat(timespec="seconds")
    title, head, (sh, sr) = _summary(ev)
    parts = ["# HST surrogate accuracy report", "", f"**{head}**", "",
             f"## {title}", "", SUMMARY_TEXT, "", _md_table(sh, sr), "",
             "## What it was made from", "", f"Made {when} from:", ""]
    parts += [f"- {ln}" for ln in _provenance_lines(ev)]
    for title, text, (headers, rows) in sections:
        parts += ["", f"## {title}", ""]
        if text:
            parts += [text, ""]
        if headers:
            parts.append(_md_table(headers, rows))
    parts += ["", "## Figures", ""]
    for label, p in figs:
        parts += [f"![{label}]({os.path.relpath(p, out)})", ""]
    return "\n".join(parts) + "\n"


_CSS = ("body{font-family:sans-serif;max-width:1200px;margin:1em auto;padding:0 1em}"
        "table{border-collapse:collapse;margin:0.5em 0 1.5em}"
        "th,td{border:1px solid #bbb;padding:3px 8px;text-align:right;font-size:13px}"
        "th{background:#eee}td:first-child,td:nth-child(2){text-align:left}"
        "img{max-width:100%;border:1px solid #ddd;margin:0.5em 0}code{background:#f4f4f4}"
        ".headline{font-size:17px;font-weight:bold;padding:8px 12px;background:#eef6ee;"
        "border-left:5px solid #3a7d3a}.headline.short{background:#fdf3e3;"
        "border-left-color:#c77f00}.note{font-size:12px;color:#555}"
        "table.summary td:last-child{text-align:left;max-width:380px}"
        "table.summary td:nth-child(2){font-weight:bold}")


def _html(ev, sections, figs) -> str:
    when = _dt.datetime.now().isoformat(timespec="seconds")

    def code(s):  # `x` -> <code>x</code>
        parts = html.escape(s).split("`")
        return "".join(f"<code>{p}</code>" if i % 2 else p for i, p in enumerate(parts))

    title, head, (sh, sr) = _summary(ev)
    body = ["<h1>HST surrogate accuracy report</h1>",
            f'<p class="headline{"" if head.startswith("All") else " short"}">'
            f'{html.escape(head)}</p>',
            f"<h2>{html.escape(title)}</h2>", _html_table(sh, sr, "summary"),
            f'<p class="note">{code(SUMMARY_TEXT)}</p>',
            f"<h2>What it was made from</h2><p>Made {when} from:</p><ul>"]
    body += [f"<li>{code(ln)}</li>" for ln in _provenance_lines(ev)]
    body.append("</ul>")
    for title, text, (headers, rows) in sections:
        body.append(f"<h2>{html.escape(title)}</h2>")
        if text:
            body.append(f"<p>{html.escape(text)}</p>")
        if headers:
            body.append(_html_table(headers, rows))
    body.append("<h2>Figures</h2>")
    for label, p in figs:
        data = base64.b64encode(Path(p).read_bytes()).decode()
        body.append(f'<figure><img alt="{html.escape(label)}" src="data:image/png;base64,'
                    f'{data}"><figcaption>{html.escape(label)}</figcaption></figure>')
    return ("<!DOCTYPE html><html><head><meta charset='utf-8'><title>HST surrogate accuracy "
            f"report</title><style>{_CSS}</style></head><body>{''.join(body)}</body></html>\n")
