"""What the reduced model's neutral balance costs with the swash's crossing deficit and the
resting low side (``surrogate.swash_ripple``, ``rom_neutral.neutral_low_side``), against
the balance without them (the deficit zero, the low side at the charge relief's setting).

    python benchmarks/neutral_crossings.py [--models MODELDIR] [--n 4096]

MODELDIR/rom is what ``hst train`` wrote. On ``--n`` random designs of its space, one run,
ABBA order, three rounds: the ROM's neutral group as it is, against the same group with
the two terms taken out. Prints the ratio of their median CPU (no absolute time) and how
far the two answers lie apart.
"""
import argparse
import sys
import time
from pathlib import Path
from unittest import mock

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--models", default="models")
    ap.add_argument("--n", type=int, default=4096)
    args = ap.parse_args(argv)
    from surrogate import rom_neutral as RN
    from surrogate.data import CTQS
    from surrogate.registry import load_model
    path = Path(args.models) / "rom"
    if not (path / "model.json").is_file():
        print(f"no rom in {args.models}: train one (hst train --model rom); nothing to measure")
        return 0
    m = load_model(str(path))
    X = m.space_.from_unit(np.random.default_rng(0).random((args.n, len(m.space_.names))))
    wanted = np.array([c == "neutral_pressure_fn_psi" for c in CTQS])

    def now():
        return m._predict(X, False, wanted)[0][:, 0]

    def without():
        with mock.patch.object(RN, "crossing_deficit", lambda p, q, dp: np.zeros_like(dp)), \
                mock.patch.object(RN, "neutral_low_side", lambda p, q: q["p_charge"]):
            return m._predict(X, False, wanted)[0][:, 0]

    now(), without()                                    # compile and warm the caches
    cpu = {"with": [], "without": []}
    out = {}
    for _ in range(3):
        for name, fn in (("with", now), ("without", without), ("without", without),
                         ("with", now)):
            t = time.process_time()
            out[name] = fn()
            cpu[name].append(time.process_time() - t)
    ratio = np.median(cpu["with"]) / np.median(cpu["without"])
    d = np.abs(out["with"] - out["without"])
    print(f"{args.n} designs, neutral group of {path}: with the crossing deficit and the "
          f"resting low side / without = {ratio:.2f} x the CPU (median of 6 each, ABBA)")
    print(f"their neutral pressures differ by {np.median(d):.3f} psi (median), "
          f"{d.max():.3f} psi at most (the coefficients are the ones fitted with both)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
