"""How a scheduled data set grew and what its models learnt after each run.

Each evaluated job appends one line to ``<models_dir>/history.jsonl``: the data set's size
and batches (how many chosen space-filling, how many by the adaptive rule) and every
model's held-out R^2 per CTQ. The held-out designs of a data set are drawn from its
space-filling batches only (``Dataset.heldout_mask``), so the lines compare. The report
shows the batches of the manifest and these lines as a table and a plot of the best
held-out 1 - R^2 against the number of high-fidelity designs.
"""
from __future__ import annotations

import json
import time
from pathlib import Path

HISTORY_FILE = "history.jsonl"


def rule_of(batch: dict) -> str:
    return (batch.get("sampling") or {}).get("rule", "lhs")


def record(ev, manifest: dict) -> dict:
    """The line of one evaluated job (``ev``: ``pipelines.jobs.evaluation.Evaluation``)."""
    batches = manifest.get("batches", [])
    r2: dict[str, dict[str, float]] = {}
    for row in ev.metrics.itertuples():
        r2.setdefault(row.model, {})[row.ctq] = float(row.r2)
    return {"finished": time.strftime("%Y-%m-%dT%H:%M:%S"),
            "n_designs": int(manifest.get("n_designs", 0)),
            "n_ok": int(manifest.get("n_ok", 0)), "n_batches": len(batches),
            "n_adaptive_batches": sum(rule_of(b) != "lhs" for b in batches),
            "n_heldout": int(ev.dataset.get("n_heldout", 0)), "r2": r2}


def append(models_dir, line: dict) -> None:
    p = Path(models_dir) / HISTORY_FILE
    p.parent.mkdir(parents=True, exist_ok=True)
    with open(p, "a") as fh:
        fh.write(json.dumps(line) + "\n")


def read(models_dir) -> list[dict]:
    """The lines of ``history.jsonl`` (a torn last line is skipped)."""
    p = Path(models_dir) / HISTORY_FILE
    if not p.is_file():
        return []
    out = []
    for ln in p.read_text().splitlines():
        try:
            out.append(json.loads(ln))
        except json.JSONDecodeError:
            continue
    return out


def batch_rows(batches: list[dict]) -> tuple[list[str], list[list[str]]]:
    """The data set's batches: size, rule, the model that chose them, when."""
    headers = ["batch", "designs", "ok", "rule", "chosen by", "finished"]
    rows = []
    for b in batches:
        rule = b.get("sampling") or {}
        model = rule.get("model") or {}
        by = (f"{model.get('name')} (version {model.get('version') or model.get('ref')})"
              if model else "-")
        rows.append([f"{int(b['batch']):05d}", str(b.get("n", "")), str(b.get("n_ok", "")),
                     rule.get("rule", "lhs"), by, str(b.get("finished", ""))[:19]])
    return headers, rows


def history_rows(lines: list[dict], ctqs) -> tuple[list[str], list[list[str]]]:
    """One row per evaluated job: designs, batches, best held-out R^2 per CTQ (model)."""
    headers = ["run finished", "designs", "batches (adaptive)", "held out",
               *[f"best R^2 {c}" for c in ctqs]]
    rows = []
    for h in lines:
        cells = []
        for c in ctqs:
            best = max(((m, v[c]) for m, v in h["r2"].items() if c in v),
                       key=lambda t: t[1], default=None)
            cells.append("n/a" if best is None else f"{best[1]:.4f} ({best[0]})")
        rows.append([h["finished"], str(h["n_designs"]),
                     f"{h['n_batches']} ({h['n_adaptive_batches']})", str(h["n_heldout"]),
                     *cells])
    return headers, rows


def history_plot(lines: list[dict], ctqs, path: Path) -> Path | None:
    """Best held-out 1 - R^2 per CTQ against the number of designs (log scale)."""
    if len(lines) < 2:
        return None
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    fig, ax = plt.subplots(figsize=(7, 4))
    n = [h["n_designs"] for h in lines]
    for c in ctqs:
        best = [max((v[c] for v in h["r2"].values() if c in v), default=float("nan"))
                for h in lines]
        ax.semilogy(n, [max(1.0 - b, 1e-6) for b in best], "o-", label=c)
    for h in lines:
        if h["n_adaptive_batches"]:
            ax.axvline(h["n_designs"], color="0.85", lw=0.8, zorder=0)
    ax.set_xlabel("high-fidelity designs in the data set")
    ax.set_ylabel("best held-out 1 - R^2")
    ax.set_title("accuracy after each scheduled run (grey: runs with adaptive batches)",
                 fontsize=9)
    ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)
    return path
