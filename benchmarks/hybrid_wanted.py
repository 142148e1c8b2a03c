"""What a hybrid asked for one neutral pressure costs, against what it cost before it
computed only the wanted CTQs of its reduced model (commit 0c8a0c0).

    python benchmarks/hybrid_wanted.py [--models MODELDIR] [--n 4096]

MODELDIR/hybrid is what ``hst train`` wrote. On ``--n`` random designs of its space, one
run: today's ``_predict`` with only ``neutral_pressure_rn_psi`` wanted (the ROM's neutral
group, then the neutral learner) against the way before (the ROM's every CTQ and its
parts, then the same learner), in ABBA order, three rounds; both give the same numbers
(checked). Prints the ratio of their median CPU, no absolute time.
"""
import argparse
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--models", default="models")
    ap.add_argument("--n", type=int, default=4096)
    args = ap.parse_args(argv)
    from surrogate.data import CTQS
    from surrogate.registry import load_model
    path = Path(args.models) / "hybrid"
    if not (path / "model.json").is_file():
        print(f"no hybrid in {args.models}: train one (hst train --model hybrid); nothing "
              "to measure")
        return 0
    m = load_model(str(path))
    X = m.space_.from_unit(np.random.default_rng(0).random((args.n, len(m.space_.names))))
    wanted = np.array([c == "neutral_pressure_rn_psi" for c in CTQS])
    k = int(np.flatnonzero(wanted)[0])

    def now():
        return m._predict(X, False, wanted)[0][:, k]

    def before():        # the ROM's every CTQ and parts, then the wanted learner
        base, parts = m.rom_.predict_parts(X, parts=True)
        mean = base.copy()
        for (cols, with_rom), learner in zip(m.parts_, m.learners_):
            if wanted[cols].any():
                corr, _ = m._learner_predict(learner, m.features(X, base, with_rom, parts),
                                             False)
                mean[:, cols] += corr
        return mean[:, k]

    assert np.array_equal(now(), before())
    cpu = {now: [], before: []}
    for f in (now, before, before, now) * 3:
        t0 = time.process_time()
        f()
        cpu[f].append(time.process_time() - t0)
    ratio = np.median(cpu[before]) / np.median(cpu[now])
    print(f"{args.models}: a hybrid asked for one neutral pressure on {args.n} designs, "
          f"before / now: {ratio:.1f} x the CPU (median of 6 calls each, ABBA, one run)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
