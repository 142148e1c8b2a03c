"""The report of ``hst robust``: the answer on the first screen (what moved, from and to;
the share before and after on the surrogate and on the full model with their intervals;
the neutral pressures of both clouds against the spec; the price in the other CTQs),
then the rounds, the proof's units and the cost. HTML (plots embedded), Markdown (plots
beside it) and ``robust.json``."""
from __future__ import annotations

import base64
import html
from pathlib import Path

import numpy as np

from highfid.ctq import CTQ_UNITS
from pipelines.reports.tables import _html_table, _md_table
from surrogate.jsonable import write_json

TITLE = "Robust design"


def _plt():
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    return plt


def headline(r) -> list[str]:
    """The first screen's sentences (``RobustResult.lines`` without the cost)."""
    return [x for x in r.lines() if not x.startswith("cost:")]


def clouds_plot(r, tf, path: Path, lm=None) -> Path | None:
    """One panel per spec'd CTQ: the start's and the found design's clouds of built units,
    on the surrogate (filled: ``CLOUD_UNITS`` plain units each) and on the full model
    (outlines: the start's plain units; the found design's proof units, weighted by their
    importance weights), with the spec limits."""
    if not r.clouds:
        return None
    plt = _plt()
    proof = r.proofs.get("after")
    start = (r.start.get("full_model") or {}).get("values")
    ctqs = list(tf.specs)
    fig, axes = plt.subplots(1, len(ctqs), figsize=(5.4 * len(ctqs), 3.5), squeeze=False)
    for ax, c in zip(axes[0], ctqs):
        allv = np.concatenate([v[c] for v in r.clouds.values()])
        lim = tf.specs[c]
        lo, hi = np.percentile(allv, [0.2, 99.8])
        lo, hi = min([lo] + list(lim.values())), max([hi] + list(lim.values()))
        pad = 0.04 * (hi - lo)
        bins = np.linspace(lo - pad, hi + pad, 60)
        coarse = np.linspace(lo - pad, hi + pad, 24)
        for key, colour, what in (("start", "#999999", "start"), ("found", "#4c72b0",
                                                                 "found design")):
            if key in r.clouds:
                ax.hist(r.clouds[key][c], bins=bins, density=True, color=colour, alpha=0.55,
                        label=f"{what}, surrogate ({len(r.clouds[key][c]):,} units)")
        if start is not None:
            ax.hist(start[c], bins=coarse, density=True, histtype="step", color="#444444",
                    lw=1.5, label=f"start, full model ({len(start[c])} units)")
        if proof is not None:
            f = proof.frame[proof.frame.status == "ok"]
            ax.hist(f[c], bins=coarse, density=True, weights=f["weight"], histtype="step",
                    color="#1f3a93", lw=1.5,
                    label=f"found, full model ({len(f)} units, weighted)")
        for k, v in lim.items():
            ax.axvline(v, color="#c44e52", lw=2)
            ax.text(v, ax.get_ylim()[1] * 0.97, f" {k} {v:g}", color="#c44e52", fontsize=8,
                    va="top")
        ax.set_xlabel(f"{c} [{CTQ_UNITS.get(c, '')}]")
        ax.set_yticks([])
        ax.legend(fontsize=7, loc="upper left")
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)
    return path


def front_plot(r, path: Path) -> Path | None:
    """The Pareto front: share (log) against the CTQ, surrogate and full model."""
    if not r.front:
        return None
    plt = _plt()
    fig, ax = plt.subplots(figsize=(6.5, 4.0))
    y = [f["ctq_value"] for f in r.front]
    s = np.array([[f["share"]["share"], f["share"]["lo"], f["share"]["hi"]] for f in r.front])
    floor = 1e-7
    ax.errorbar(np.maximum(s[:, 0], floor), y,
                xerr=[np.maximum(s[:, 0] - s[:, 1], 0), s[:, 2] - s[:, 0]], fmt="o",
                color="#4c72b0", label="surrogate (95 % interval)")
    fm = [f.get("full_model") for f in r.front]
    if all(fm):
        q = np.array([[f["share"], f["lo"], f["hi"]] for f in fm])
        ax.errorbar(np.maximum(q[:, 0], floor), y,
                    xerr=[np.maximum(q[:, 0] - q[:, 1], 0), q[:, 2] - q[:, 0]], fmt="s",
                    mfc="none", color="black", label="full model (95 % interval)")
    ax.set_xscale("log")
    ax.set_xlabel("share of built units outside spec")
    ax.set_ylabel(f"{r.ctq} [{CTQ_UNITS.get(r.ctq, '')}] (nominal)")
    ax.legend(fontsize=8)
    ax.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)
    return path


def sections(r) -> list[tuple[str, tuple[list[str], list[list[str]]]]]:
    out = []
    if r.moved:
        out.append(("What moved", (["parameter", "from", "to"],
                                   [[k, f"{v['from']:.5g}", f"{v['to']:.5g}"]
                                    for k, v in r.moved.items()])))
    if r.ctqs:
        out.append(("The price in the nominal CTQs (surrogate)",
                    (["CTQ", "start", "found", "change"],
                     [[c, f"{r.start_ctqs[c]:.4g}", f"{v:.4g}",
                       f"{v - r.start_ctqs[c]:+.3g} {CTQ_UNITS.get(c, '')}"]
                      for c, v in r.ctqs.items() if c in r.start_ctqs])))
    if r.rounds:
        out.append(("Rounds", (["round", "aimed at", "moved", "surrogate share",
                                "full model share", "action"],
                               [[str(x["round"]), f"{100 * x['target']:.3g} %",
                                 ", ".join(f"{k} -> {v['to']:.4g}"
                                           for k, v in (x["moved"] or {}).items()) or "-",
                                 _pct(x["share"]) if x["share"] else "-",
                                 _pct(x["full_model"]) if x["full_model"] else "-",
                                 x["action"]] for x in r.rounds])))
    if r.front:
        out.append(("The front", ([r.ctq, "surrogate share", "full model share", "labels",
                                   "moved"],
                                  [[f"{f['ctq_value']:.4g}", _pct(f["share"]),
                                    _pct(f["full_model"]) if f.get("full_model") else "-",
                                    str(f["full_model"]["units"]) if f.get("full_model")
                                    else "-", ", ".join(f["moved"]) or "-"]
                                   for f in r.front])))
    c = r.cost
    out.append(("Cost", (["search CPU", "candidates", "surrogate evaluations",
                          "full-model labels", "proof wall time"],
                         [[f"{c.get('search_cpu_s', 0):.0f} s", str(c.get("candidates", 0)),
                           str(c.get("model_evaluations", 0)), str(c.get("labels", 0)),
                           f"{c.get('proof_wall_s', 0):.0f} s"]])))
    return out


def _pct(s: dict) -> str:
    return f"{100 * s['share']:.3g} % ({100 * s['lo']:.3g}-{100 * s['hi']:.3g} %)"


def write(r, out_dir, tf) -> dict:
    """Write ``robust.html``, ``robust.md``, ``robust.json`` and the plots into
    ``out_dir``; returns their paths."""
    out = Path(out_dir)
    (out / "plots").mkdir(parents=True, exist_ok=True)
    figs = [f for f in (clouds_plot(r, tf, out / "plots" / "clouds.png"),
                        front_plot(r, out / "plots" / "front.png")) if f is not None]
    head = headline(r)
    title = f"{TITLE}: {r.mode}" + (f", target {100 * r.target:g} %" if r.target else "")
    imgs = "".join(f'<img alt="{f.stem}" src="data:image/png;base64,'
                   f'{base64.b64encode(f.read_bytes()).decode()}" style="max-width:100%">'
                   for f in figs)
    page = ["<!doctype html><html><head><meta charset='utf-8'><title>"
            f"{html.escape(title)}</title><style>body{{font-family:sans-serif;margin:1.2em;"
            "max-width:1400px}} table{border-collapse:collapse;font-size:13px;margin:.5em 0}"
            " td,th{border:1px solid #ccc;padding:3px 7px;text-align:right}"
            " td:first-child,th:first-child{text-align:left}"
            " .answer{font-size:16px;background:#f3f6fb;border-left:5px solid #4c72b0;"
            "padding:.6em 1em}</style></head><body>",
            f"<h1>{html.escape(title)}</h1>",
            "<div class='answer'>" + "".join(f"<p>{html.escape(x)}</p>" for x in head)
            + "</div>", imgs]
    secs = sections(r)
    for t, (h, rows) in secs:
        page += [f"<h2>{html.escape(t)}</h2>", _html_table(h, rows)]
    page.append("</body></html>")
    (out / "robust.html").write_text("\n".join(page))
    md = [f"# {title}", ""] + [f"**{x}**  " for x in head] + [""]
    md += [f"![{f.stem}](plots/{f.name})" for f in figs] + [""]
    for t, (h, rows) in secs:
        md += [f"## {t}", "", _md_table(h, rows), ""]
    (out / "robust.md").write_text("\n".join(md))
    write_json(out / "robust.json", r.to_dict())
    return {"html": out / "robust.html", "md": out / "robust.md", "json": out / "robust.json"}
