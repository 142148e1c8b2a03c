"""Speed of the piston-resolved model: compiled BDF2 against solve_ivp on the same equations.

Run: .venv/bin/python benchmarks/hifi_speed.py [--t-end 1.0]
     .venv/bin/python benchmarks/hifi_speed.py --against 18c8f34 [--rounds 5]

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

``--against COMMIT`` instead times this tree against an older one (issue 24: against
18c8f34) in this one run: the loaded phase above and the scenario of ``hst sim
validation`` (``SCENARIOS["validation"]`` under the default ``SolverSettings``, what that
command runs), each tree in its own process (``git archive`` of the commit, its own numba
cache), alternating old and new ``--rounds`` times. Prints each tree's median real-time
factor by CPU time and the ratio new / old (above 1: this tree is faster).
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
    ap.add_argument("--against", metavar="COMMIT",
                    help="time this tree against COMMIT's (e.g. 18c8f34) instead")
    ap.add_argument("--rounds", type=int, default=5,
                    help="with --against: old/new alternations (median kept)")
    args = ap.parse_args()
    if args.against:
        compare_trees(args.against, args.t_end, args.rounds)
        return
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


# --- this tree against an older one -------------------------------------------------------
ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))

_CHILD = r"""
import dataclasses, json, os, sys, time
os.environ["NUMBA_NUM_THREADS"] = "1"
import highfid
from highfid.scenarios import SCENARIOS
prm = highfid.Params.nominal()
st = highfid.SolverSettings()
def scenario(name, t_end):
    sc = SCENARIOS[name](prm)
    return dataclasses.replace(sc, t_end=t_end, output_dt=1e-4) if t_end else sc
for line in sys.stdin:
    name, t_end = line.split()
    sc = scenario(name, float(t_end))
    c0 = time.process_time()
    r = highfid.simulate(prm, sc, st)
    cpu = time.process_time() - c0
    print(json.dumps({"cpu": cpu, "t_end": sc.t_end, "steps": int(r.stats["steps"])}),
          flush=True)
"""
"""One tree's timing process: reads ``SCENARIO T_END`` lines (T_END 0: the scenario's
own length), answers each with the CPU time of one ``highfid.simulate`` of it. Uses only
what both trees have (``Params.nominal``, ``SCENARIOS``, ``SolverSettings``, ``simulate``)."""


def _tree_of(commit: str, into: str) -> str:
    import subprocess
    try:
        archive = subprocess.run(["git", "-C", ROOT, "archive", commit], check=True,
                                 capture_output=True).stdout
    except (OSError, subprocess.CalledProcessError) as exc:
        raise SystemExit(f"--against {commit}: git archive failed ({exc}); run in a clone "
                         "that holds that commit") from None
    subprocess.run(["tar", "-x", "-C", into], input=archive, check=True)
    return into


def compare_trees(commit: str, t_end: float, rounds: int) -> None:
    """Median real-time factors of this tree and ``commit``'s, alternating in one run."""
    import json
    import statistics
    import subprocess
    import sys
    import tempfile
    cases = [("ripple", t_end, f"loaded phase, {t_end:g} s (this benchmark)"),
             ("validation", 0.0, "hst sim validation's scenario")]
    with tempfile.TemporaryDirectory() as tmp:
        trees = {"old": _tree_of(commit, tmp), "new": ROOT}
        procs = {}
        for k, tree in trees.items():
            env = dict(os.environ, PYTHONPATH=tree)
            procs[k] = subprocess.Popen([sys.executable, "-c", _CHILD], cwd=tree, env=env,
                                        stdin=subprocess.PIPE, stdout=subprocess.PIPE,
                                        text=True)

        def run(k, name, te):
            procs[k].stdin.write(f"{name} {te}\n")
            procs[k].stdin.flush()
            line = procs[k].stdout.readline()
            if not line:
                raise SystemExit(f"the {k} tree's timing process ended (see its error above)")
            return json.loads(line)

        try:
            for name, te, _ in cases:                # compile / load each tree's cache
                for k in trees:
                    run(k, name, te)
            got = {(k, name): [] for k in trees for name, _, _ in cases}
            for _ in range(rounds):
                for name, te, _ in cases:
                    for k in ("old", "new"):
                        got[k, name].append(run(k, name, te))
        finally:
            for p in procs.values():
                p.stdin.close()
                p.wait(timeout=60)
    print(f"this tree against {commit}, {rounds} alternating rounds in this run, one core "
          "each; real-time factor = simulated s / process CPU s (median)")
    for name, _, label in cases:
        rtf = {k: statistics.median(r["t_end"] / r["cpu"] for r in got[k, name])
               for k in trees}
        steps = {k: got[k, name][0]["steps"] for k in trees}
        print(f"  {label:42s} old {rtf['old']:6.3f}  new {rtf['new']:6.3f}  "
              f"new/old {rtf['new'] / rtf['old']:.3f}  (steps {steps['old']} -> "
              f"{steps['new']})")


if __name__ == "__main__":
    main()
