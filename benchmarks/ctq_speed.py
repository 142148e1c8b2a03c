"""Wall time of ``highfid.evaluate_ctqs`` per design on one core (issue 3: under 3 s).

Run: .venv/bin/python benchmarks/ctq_speed.py [--n 3]

Prints, for the nominal design and a few designs around it, the time per design (CPU
time of this process: one dedicated core) as a fraction of the 3 s budget and the
simulated seconds it covers (the real-time factor of the three CTQ runs), all measured
in this run after compilation.
"""
from __future__ import annotations

import argparse
import os
import time

os.environ.setdefault("NUMBA_NUM_THREADS", "1")

import highfid  # noqa: E402
from highfid import scenarios as S  # noqa: E402

BUDGET_S = 3.0


def simulated_seconds(prm) -> float:
    return (S.forward_to_neutral(prm).t_end + S.reverse_to_neutral(prm).t_end
            + S.start_from_rest(prm).t_end)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, default=3, help="repetitions at nominal")
    args = ap.parse_args()
    nominal = highfid.Params.nominal()
    highfid.evaluate_ctqs(nominal)                      # compile / load the cache
    designs = [("nominal", nominal)] * args.n + [
        ("710 rpm", nominal.replace(pump_speed_rpm=710)),
        ("1500 psi", nominal.replace(load_pressure_psi=1500)),
    ]
    for label, prm in designs:
        c0 = time.process_time()
        r = highfid.evaluate_ctqs(prm, strict=False)
        wall = time.process_time() - c0
        sim = simulated_seconds(prm)
        print(f"{label:>9}: {wall / BUDGET_S:5.2f} of the 3 s budget, {sim / wall:5.1f} "
              f"simulated s per wall s  | FN {r['neutral_pressure_fn_psi']:.2f} psi, RN "
              f"{r['neutral_pressure_rn_psi']:.2f} psi, start {r['starting_torque_nm']:.1f} "
              f"N m, ripple {r['torque_ripple_pct']:.2f} %  (CPU {wall:.2f} s, wall "
              f"{r['wall_s']:.2f} s)")


if __name__ == "__main__":
    main()
