"""The learning-curve figure of the accuracy report: per CTQ, 1 - R^2 against the number
of training designs (interior test designs solid, boundary test set dashed, log axes),
and the training CPU of every model against the same axis
(``pipelines.jobs.learning.learning_curve`` makes the rows)."""
from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd

R2_FLOOR = 1e-5
"""The lowest 1 - R^2 drawn: a perfect score sits on the axis instead of off the log."""

LINE = {"interior": "-", "boundary": "--"}
"""Line style per test set."""


def learning_plot(lc: pd.DataFrame, names, path: Path, title: str | None = None) -> Path | None:
    """Draw the rows of ``lc`` (``pipelines.jobs.learning.COLUMNS``) of the models
    ``names`` into ``path``; None when there is nothing to draw."""
    from surrogate.data import CTQS
    lc = lc[lc.model.isin(list(names))]
    if lc.empty:
        return None
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    names = [n for n in names if n in set(lc.model)]
    colours = {n: f"C{i}" for i, n in enumerate(names)}
    fig, axes = plt.subplots(1, len(CTQS) + 1, figsize=(3.6 * (len(CTQS) + 1), 3.6))
    sets = [s for s in LINE if s in set(lc["set"])]
    for ax, c in zip(axes, CTQS):
        drawn = False
        for name in names:
            for s in sets:
                t = lc[(lc.model == name) & (lc.ctq == c) & (lc["set"] == s)]
                t = t[np.isfinite(t.r2.astype(float))].sort_values("n_train")
                if len(t):          # R^2 is NaN on a test set of fewer than two designs
                    ax.plot(t.n_train, np.maximum(1.0 - t.r2.astype(float), R2_FLOOR),
                            LINE[s], marker="o", ms=3, color=colours[name],
                            label=name if s == sets[0] else None)
                    drawn = True
        if drawn:
            ax.set_xscale("log")
            ax.set_yscale("log")
        else:
            ax.text(0.5, 0.5, "no R^2: too few test designs", ha="center", va="center",
                    transform=ax.transAxes, fontsize=8)
            ax.set_xticks([])
            ax.set_yticks([])
        ax.set_title(c, fontsize=9)
        ax.set_xlabel("training designs")
        ax.grid(True, which="both", alpha=0.3)
    axes[0].set_ylabel("1 - R^2 (solid: interior, dashed: boundary)")
    for ax in axes[:-1]:      # the legend on the first panel that has curves
        if ax.get_legend_handles_labels()[0]:
            ax.legend(fontsize=7)
            break
    cpu = lc.drop_duplicates(["model", "n_train"])
    ax = axes[-1]
    for name in names:
        t = cpu[cpu.model == name].sort_values("n_train")
        ax.plot(t.n_train, np.maximum(t.cpu_s.astype(float), 1e-3), "o-", ms=3,
                color=colours[name], label=name)
    ax.set_xscale("log")
    ax.set_yscale("log")
    ax.set_title("training CPU", fontsize=9)
    ax.set_xlabel("training designs")
    ax.set_ylabel("CPU of the fit [s]")
    ax.grid(True, which="both", alpha=0.3)
    fig.suptitle(title or ("learning curve" + (f": {names[0]}" if len(names) == 1 else "s")))
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)
    return Path(path)
