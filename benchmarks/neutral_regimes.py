"""Which neutral regime each part of the design space is in (issue 7), measured.

Run: .venv/bin/python benchmarks/neutral_regimes.py [--n 100] [--seed 0] [--workers 2]

At neutral the swash settles at its equilibrium angle and the residual displacement of
that angle either turns the free motor (creeping: the loop holds what the motor
friction needs at the creep speed) or is absorbed with the motor stalled (the swivel
moment's pressure feedback destrokes the swash until the flow balances leakage). A
creeping loop may also hunt: the loop/flywheel mode, fed by a swash that the loop
pressure strokes (valve plate indexed against the rotation) and by the falling
Stribeck curve, settles in a limit cycle instead of a steady creep.

For N Latin-hypercube designs of the default space this runs the forward-to-neutral
CTQ (``highfid.ctq.settled_neutral``) and prints the share of each regime, the creep
speeds, the window lengths the CTQ needed, and the regime against the pump speed, the
null offset and the plate index (thirds of their ranges). Shares are ratios measured in
this run; nothing here is a test.
"""
from __future__ import annotations

import argparse
import math
import os
import sys
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

os.environ.setdefault("NUMBA_NUM_THREADS", "1")
sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import numpy as np  # noqa: E402
import pandas as pd  # noqa: E402

HUNTING_CV = 0.1
"""A creeping loop hunts when the standard deviation of |p1 - p2| over the neutral
window exceeds this fraction of its mean (a steady creep holds a few per cent: the
pump ripple and the motor's pitch)."""


def classify(values: dict) -> dict:
    from dataset.space import DesignSpace
    from highfid import ctq
    space = DesignSpace.default()
    prm = space.params_for(values)
    row = dict(values)
    try:
        v, ok, res = ctq.settled_neutral(prm, 1, strict=False)
        a, b = res.scenario.meta["neutral_window"]
        sig = res.signals.loc[a:b]
        dp = (sig.p1_bar - sig.p2_bar).abs()
        try:
            regime, speed = ctq.neutral_regime(res.signals, a, b)
        except ctq.NotSettledError:
            regime, speed = "creeping too slowly to settle", math.nan
        if regime == "creeping" and dp.std() > HUNTING_CV * dp.mean():
            regime = "creeping, hunting"
        row.update(neutral_psi=v, settled=ok, regime=regime, creep_rad_s=speed,
                   window_s=b - a)
    except Exception as exc:  # noqa: BLE001 - a failed design is a result here
        row.update(neutral_psi=math.nan, settled=False, regime=f"failed ({type(exc).__name__})",
                   creep_rad_s=math.nan, window_s=math.nan)
    return row


def main() -> None:
    from dataset.sample import latin_hypercube
    from dataset.space import DesignSpace
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, default=100)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--workers", type=int, default=os.cpu_count() or 1)
    ap.add_argument("--out", help="write the designs and their regimes (CSV)")
    args = ap.parse_args()
    space = DesignSpace.default()
    X = space.from_unit(latin_hypercube(space.d, args.n, args.seed))
    designs = [dict(zip(space.names, map(float, x))) for x in X]
    with ProcessPoolExecutor(args.workers) as ex:
        frame = pd.DataFrame(list(ex.map(classify, designs)))
    if args.out:
        frame.to_csv(args.out, index=False)
    print(f"{args.n} designs of the default space (seed {args.seed}), forward to neutral")
    share = frame["regime"].value_counts(normalize=True)
    for regime, s in share.items():
        part = frame[frame["regime"] == regime]
        print(f"  {regime:<32} {100 * s:5.1f} %   neutral {part.neutral_psi.min():6.2f} to "
              f"{part.neutral_psi.max():6.2f} psi")
    creep = frame[frame["regime"].str.startswith("creeping")]["creep_rad_s"].dropna()
    if len(creep):
        q = np.quantile(creep, [0.05, 0.5, 0.95])
        print(f"creep speed (5/50/95 %): {q[0]:.3f} / {q[1]:.3f} / {q[2]:.3f} rad/s")
    w = frame["window_s"].dropna()
    print(f"neutral window (50/90/max): {w.median():.1f} / {w.quantile(0.9):.1f} / "
          f"{w.max():.1f} s (the shortest is 2 s)")
    for name in ("pump_speed_rpm", "servo_null_offset", "pump_plate_index"):
        p = space.parameter(name)
        edges = np.linspace(p.lo, p.hi, 4)
        print(f"by {name} (thirds of [{p.lo:.4g}, {p.hi:.4g}]):")
        for k in range(3):
            part = frame[(frame[name] >= edges[k]) & (frame[name] <= edges[k + 1])]
            s = part["regime"].value_counts(normalize=True)
            print(f"  [{edges[k]:.4g}, {edges[k + 1]:.4g}]: "
                  + ", ".join(f"{r} {100 * v:.0f} %" for r, v in s.items()))


if __name__ == "__main__":
    main()
