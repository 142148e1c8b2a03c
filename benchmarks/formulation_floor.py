"""The CPU floor of the label definitions: phase lengths cut to almost nothing, against
the reference, interleaved in one run (issue 24).

    .venv/bin/python benchmarks/formulation_floor.py [--designs 10] [--boundary N]
        [--formulations reference,fast,floor,floor4]

``floor`` keeps every definition and guard of the labels (the doubled ripple and neutral
windows, whole pitches, the two-pitch creep window, the unsettled-window shifts) and
cuts what the formulation may choose to the bone: 0.05 s loaded settling before the
ripple window, a 0.2 s reverse loaded phase, 0.2 s neutral settling, a 1 s shortest
neutral window, the fast trial's doubled neutral step. ``floor4`` is ``floor`` with the
neutral step four times the default. Printed: per formulation the CPU summary, the CTQ
moves against the reference, and the per-design CPU ratios (median, slowest design).
"""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

import numpy as np  # noqa: E402

import ctq_speed as B  # noqa: E402
import highfid  # noqa: E402
from highfid import formulation as F  # noqa: E402

FLOOR = F.Formulation("floor", ripple_settle_s=0.05, ripple_window_s=2.0,
                      reverse_loaded_s=0.2, neutral_settle_s=0.2, neutral_window_s=1.0,
                      neutral_dt_factor=2.0, unsettled_shifts=3)
FLOOR4 = F.Formulation("floor4", ripple_settle_s=0.05, ripple_window_s=2.0,
                       reverse_loaded_s=0.2, neutral_settle_s=0.2, neutral_window_s=1.0,
                       neutral_dt_factor=4.0, unsettled_shifts=3)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--designs", type=int, default=10, help="LHS designs besides nominal")
    ap.add_argument("--boundary", type=int, default=0, metavar="N",
                    help="N designs on the faces and corners instead")
    ap.add_argument("--seed", type=int, default=7)
    ap.add_argument("--formulations", default="reference,fast,floor,floor4")
    args = ap.parse_args(argv)
    for f in (FLOOR, FLOOR4):                 # selectable by name for this run only
        F.FORMULATIONS.setdefault(f.name, f)
    names = [n.strip() for n in args.formulations.split(",")]
    highfid.evaluate_ctqs(highfid.Params.nominal())              # compile / load the cache
    items = B.boundary_items(args.boundary, args.seed) if args.boundary else \
        B.designs(args.designs, args.seed)
    rows = {f: [] for f in names}
    for item in items:                     # interleaved: all see the same machine load
        for f in names:
            rows[f] += B.time_designs([item], f)
    for f in names:
        B.print_summary(B.summary(rows[f]), f"formulation {f}")
    ref = rows[names[0]]
    slow = int(np.argmax([r["cpu_s"] for r in ref]))
    for f in names[1:]:
        B.compare(dict(rows=ref), rows[f], {})
        ratio = np.array([a["cpu_s"] / b["cpu_s"] for a, b in zip(ref, rows[f])])
        print(f"{f}: CPU ratio {names[0]}/{f} per design: median {np.median(ratio):.2f}x, "
              f"lowest {ratio.min():.2f}x, on the slowest {names[0]} design "
              f"({ref[slow]['label']}) {ratio[slow]:.2f}x")
    return 0


if __name__ == "__main__":
    sys.exit(main())
