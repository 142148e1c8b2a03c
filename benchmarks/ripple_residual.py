"""Where the reduced model's torque ripple misses (issue 37, item 2): its residual on the
training designs and on the boundary test set, against each design parameter.

    python benchmarks/ripple_residual.py --dataset DIR --models MODELDIR [--top 5]

Prints per set the residual's rms and max [percentage points], the correlation of the
residual (signed and absolute) with each design parameter on the unit cube of the
trained space, strongest first, and the designs with the largest residual. A
measurement, not a test; no time is printed.
"""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np
import pandas as pd

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

CTQ = "torque_ripple_pct"


def residual_table(rom, d, space, top: int) -> tuple[str, pd.DataFrame, pd.DataFrame]:
    """(headline, correlations, worst designs) of the ROM's ripple residual on set ``d``."""
    y = d.Y[CTQ].to_numpy(float)
    p = rom.predict(d.X)[CTQ].to_numpy(float)
    r = y - p
    U = pd.DataFrame(space.to_unit(d.X.to_numpy(float)), columns=d.X.columns)
    head = (f"n {len(r)}, ripple {y.min():.2f}..{y.max():.2f} %, residual rms "
            f"{np.sqrt(np.mean(r ** 2)):.3f} pp, max {np.abs(r).max():.3f} pp")
    corr = pd.DataFrame({"corr res": {k: np.corrcoef(U[k], r)[0, 1] for k in U},
                         "corr |res|": {k: np.corrcoef(U[k], np.abs(r))[0, 1] for k in U}})
    corr = corr.sort_values("corr res", key=abs, ascending=False)
    worst = np.argsort(-np.abs(r))[:top]
    w = U.iloc[worst].round(2).assign(ripple=y[worst].round(3), rom=p[worst].round(3))
    return head, corr, w


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--dataset", required=True)
    ap.add_argument("--models", required=True)
    ap.add_argument("--top", type=int, default=5)
    args = ap.parse_args(argv)
    from pipelines.jobs.evaluation import load_split_data
    from surrogate.registry import load_model
    data = load_split_data(args.dataset, args.models)
    rom = load_model(str(Path(args.models) / "rom"))
    pd.set_option("display.width", 250)
    sets = {"training designs": data.train, "boundary test set": data.boundary_test}
    for name, d in sets.items():
        if d is None:
            continue
        head, corr, worst = residual_table(rom, d, data.ds.space, args.top)
        print(f"== {name}: {head}")
        print(corr.head(6).to_string(float_format=lambda v: f"{v:+.2f}"))
        print(worst.to_string())
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
