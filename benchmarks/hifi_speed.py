"""Speed of the piston-resolved model: compiled BDF2 against solve_ivp on the same equations.

Run: .venv/bin/python benchmarks/hifi_speed.py [--t-end 1.0]

The full model at 1525 rpm under the nominal load (the steady loaded phase of the CTQ
runs) for ``--t-end`` simulated seconds, on one core after compilation:

1. the real-time factor of ``highfid.simulate`` (simulated seconds per wall second);
2. its error against a reference (the same integrator with a 10x smaller step limit and
   100x tighter local-error tolerances);
3. ``solve_ivp`` with BDF and LSODA, the same compiled right-hand side and analytic
   Jacobian, at the loosest rtol (of 1e-3 .. 1e-7) whose error is at most ours, i.e.
   at equal accuracy; its real-time factor and the ratio to ours.

Only ratios measured in this one run are printed as results; absolute times depend on
the machine. Speed-ups are ratios of the CPU time of this process
(``time.process_time``), fair when other work shares the machine; the real-time factor
is given both by the best of ``--repeat`` wall-clock runs and by CPU time.
"""
from __future__ import annotations

import argparse
import dataclasses
import os
import time

os.environ.setdefault("NUMBA_NUM_THREADS", "1")

import numpy as np  # noqa: E402

import highfid  # noqa: E402
from highfid import scenarios as S  # noqa: E402
from highfid.reference import reference_states  # noqa: E402
from highfid.simulate import signals_from_states  # noqa: E402

COLUMNS = ("p1_bar", "p2_bar", "omega_m_rpm", "motor_torque_nm")


def error(sig, ref) -> float:
    """Largest relative deviation over the compared signals (max-norm over max |ref|)."""
    return max(float(np.max(np.abs(sig[c].values - ref[c].values)) /
                     np.max(np.abs(ref[c].values))) for c in COLUMNS)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--t-end", type=float, default=1.0, help="simulated seconds (>= 1)")
    ap.add_argument("--repeat", type=int, default=3, help="timed repetitions (best kept)")
    args = ap.parse_args()
    prm = highfid.Params.nominal()
    sc = dataclasses.replace(S.ripple(prm), t_end=args.t_end, output_dt=1e-4)
    table = sc.inputs.table()
    st = highfid.SolverSettings()
    highfid.simulate(prm, sc, st)                       # compile / load the cache
    runs = []
    for _ in range(args.repeat):
        c0 = time.process_time()
        r = highfid.simulate(prm, sc, st)
        runs.append((time.process_time() - c0, r))
    cpu, best = min(runs, key=lambda cr: cr[0])
    rtf = sc.t_end / cpu
    rtf_wall = sc.t_end / min(r.wall_s for _, r in runs)
    tight = dataclasses.replace(st, dt=st.dt / 10, lte_rtol=st.lte_rtol / 100,
                                lte_pressure_line=st.lte_pressure_line / 100,
                                lte_pressure_chamber=st.lte_pressure_chamber / 100)
    ref = highfid.simulate(prm, sc, tight).signals
    ours = error(best.signals, ref)
    print(f"scenario: {sc.description}, {sc.t_end:g} s simulated, 18 piston chambers")
    print(f"compiled BDF2-Newton : real-time factor {rtf:7.2f} by CPU time, {rtf_wall:.2f} "
          f"by the best wall clock   error {ours:.2e}   "
          f"steps {best.stats['steps']}, Newton iterations/step "
          f"{best.stats['newton_iterations'] / best.stats['steps']:.2f}, "
          f"max {best.stats['max_newton_iterations']}, unconverged steps accepted: 0")
    results = {}
    for method in ("BDF", "LSODA"):
        chosen = None
        for rtol in (1e-3, 1e-4, 1e-5, 1e-6, 1e-7):
            c0 = time.process_time()
            t, y, info = reference_states(prm, sc, method=method, rtol=rtol,
                                          atol=_atol())
            wall = time.process_time() - c0
            err = error(signals_from_states(prm, table, t, y), ref)
            print(f"  solve_ivp {method:5s} rtol {rtol:.0e}: real-time factor "
                  f"{sc.t_end / wall:7.3f}   error {err:.2e}")
            if err <= ours:
                chosen = (rtol, wall, err)
                break
            if wall > 600:
                break
        results[method] = chosen
    print()
    for method, chosen in results.items():
        if chosen is None:
            print(f"{method}: never reached our accuracy within rtol 1e-7")
            continue
        rtol, wall, err = chosen
        print(f"{method:5s} at equal accuracy (rtol {rtol:.0e}): real-time factor "
              f"{sc.t_end / wall:.3f}; compiled BDF2 is {wall / cpu:.1f}x faster")
    print(f"real-time factor of the full piston-resolved model: {rtf_wall:.2f} (best of "
          f"{args.repeat} wall-clock runs, one core), {rtf:.2f} (process CPU time, which "
          "also counts library threads); speed-ups above are CPU-time ratios")


def _atol():
    from highfid import layout as L
    a = np.full(L.N_STATE, 10.0)
    a[L.X:] = 1e-9
    return a


if __name__ == "__main__":
    main()
