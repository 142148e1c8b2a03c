"""CPU per design of ``highfid.evaluate_ctqs`` on one core, over designs of the default space.

    .venv/bin/python benchmarks/ctq_speed.py [--designs 32] [--seed 7] [--json OUT.json]
        [--compare BEFORE.json] [--repeat PAIRS.csv] [--profile]
        [--formulations reference,fast] [--boundary N]

* ``--designs N``: the nominal design and N Latin-hypercube designs of
  ``dataset/space.toml``, each timed by the CPU time of this process (one core) after
  compilation: median, mean, 90 % and maximum, as ratios to the 0.8 s target and the
  3 s ceiling of issue 12, and the simulated seconds per CPU second.
* ``--json OUT``: the per-design CPU and CTQs, for ``--compare`` in a later run (run the
  old tree with ``PYTHONPATH=OLD_TREE`` in the same session: same machine, same load).
* ``--compare BEFORE``: before/after table of the same designs: CPU ratios and, per
  CTQ, the largest move against the repeatability (the largest |diff| of
  ``hst dataset repeat --out PAIRS.csv``, given with ``--repeat``).
* ``--formulations reference,fast``: both formulations of ``highfid.formulation`` on
  every design, interleaved in this run (the same machine, the same load): CPU ratios
  (median, mean, the slowest design) and the CTQ moves (with ``--repeat``, against the
  repeatability). ``--boundary N``: N designs on the faces and corners of the space
  instead of the LHS designs.
* ``--profile``: where the nominal design's time goes: per phase of each CTQ run the
  simulated seconds, steps per simulated second, Newton iterations per step, error
  rejections and CPU; the share of the integration, the signal re-evaluation and the
  CTQ extraction; the cost of one right-hand side, one right-hand side with the
  Jacobian and one Schur solve, and what the Newton iterations spend in them.
"""
from __future__ import annotations

import argparse
import dataclasses
import importlib
import json
import os
import sys
import time
from pathlib import Path

os.environ.setdefault("NUMBA_NUM_THREADS", "1")
sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import numpy as np  # noqa: E402

import highfid  # noqa: E402
from highfid import CTQ_NAMES, scenarios as S  # noqa: E402

TARGET_S = 0.8
CEILING_S = 3.0
CTQS = CTQ_NAMES


def simulated_seconds(prm, formulation: str | None = None) -> float:
    """Simulated time [s] of the three CTQ runs at their shortest (no window lengthened)."""
    from highfid.formulation import DEFAULT, formulation as named
    f = named(formulation or DEFAULT)
    return (S.forward_to_neutral(prm, f).t_end + S.reverse_to_neutral(prm, f).t_end
            + S.start_from_rest(prm).t_end)


def designs(n: int, seed: int):
    """The nominal design and n LHS designs of the default space: [(label, Params)]."""
    from dataset.sample import latin_hypercube
    from dataset.space import DesignSpace
    out = [("nominal", highfid.Params.nominal())]
    if n > 0:
        space = DesignSpace.default()
        X = space.from_unit(latin_hypercube(space.d, n, seed))
        out += [(f"lhs{i:03d}", space.params_for(dict(zip(space.names, map(float, X[i])))))
                for i in range(n)]
    return out


def boundary_items(n: int, seed: int):
    """n designs on the faces and corners of the default space (each coordinate at a bound
    with probability 0.6, ``dataset.sample.boundary_points``): [(label, Params)]."""
    from dataset.sample import boundary_points
    from dataset.space import DesignSpace
    space = DesignSpace.default()
    X = space.from_unit(boundary_points(space.d, n, seed))
    return [(f"bnd{i:03d}", space.params_for(dict(zip(space.names, map(float, X[i])))))
            for i in range(n)]


def time_designs(items, formulation: str | None = None) -> list[dict]:
    from tqdm import tqdm
    settings = highfid.SolverSettings(formulation=formulation) if formulation else None
    rows = []
    for label, prm in tqdm(items, desc=f"evaluate_ctqs {formulation or ''}", unit="design"):
        c0 = time.process_time()
        try:
            r = highfid.evaluate_ctqs(prm, settings, strict=False)
            err = ""
        except Exception as e:                          # a failed design is timed too
            r, err = {}, f"{type(e).__name__}: {e}"
        cpu = time.process_time() - c0
        rows.append(dict(label=label, cpu_s=cpu, sim_s=simulated_seconds(prm, formulation),
                         error=err,
                         **{c: r.get(c, float("nan")) for c in CTQS}))
    return rows


def summary(rows) -> dict:
    cpu = np.array([r["cpu_s"] for r in rows])
    sim = np.array([r["sim_s"] for r in rows])
    return dict(n=len(rows), median=float(np.median(cpu)), mean=float(cpu.mean()),
                p90=float(np.quantile(cpu, 0.9)), max=float(cpu.max()),
                sim_per_cpu=float(sim.sum() / cpu.sum()),
                failed=sum(bool(r["error"]) for r in rows))


def print_summary(s: dict, title: str) -> None:
    print(f"{title}: {s['n']} designs, CPU per design median {s['median']:.3f} s "
          f"({s['median'] / TARGET_S:.2f} of the {TARGET_S} s target), mean {s['mean']:.3f}, "
          f"90 % {s['p90']:.3f}, max {s['max']:.3f} ({s['max'] / CEILING_S:.2f} of "
          f"{CEILING_S:g} s); {s['sim_per_cpu']:.1f} simulated s per CPU s; "
          f"{s['failed']} failed")


def repeatability(path) -> dict:
    """Largest |diff| per CTQ over every perturbation of a ``hst dataset repeat`` file."""
    import pandas as pd
    df = pd.read_csv(path)
    return {c: float(np.nanmax(np.abs(df[c] - df[c + "_tight"]))) for c in CTQS
            if c in df and c + "_tight" in df}


def compare(before: dict, after_rows, rep: dict) -> None:
    b = {r["label"]: r for r in before["rows"]}
    common = [r for r in after_rows if r["label"] in b]
    sb = summary([b[r["label"]] for r in common])
    sa = summary(common)
    print(f"\nbefore -> after on {len(common)} designs (same run): median "
          f"{sb['median']:.3f} -> {sa['median']:.3f} s ({sb['median'] / sa['median']:.2f}x), "
          f"mean {sb['mean']:.3f} -> {sa['mean']:.3f} ({sb['mean'] / sa['mean']:.2f}x), max "
          f"{sb['max']:.3f} -> {sa['max']:.3f} s")
    print(f"{'ctq':26s} {'max |move|':>10s} {'median |move|':>13s} {'repeatability':>13s} "
          f"{'within':>7s}  worst design")
    for c in CTQS:
        d = np.array([r[c] - b[r["label"]][c] for r in common])
        ok = np.isfinite(d)
        worst = common[int(np.nanargmax(np.abs(d)))]["label"] if ok.any() else "-"
        lim = rep.get(c, float("nan"))
        within = f"{np.mean(np.abs(d[ok]) <= lim):.0%}" if np.isfinite(lim) else "-"
        print(f"{c:26s} {np.nanmax(np.abs(d)):10.4g} {np.nanmedian(np.abs(d)):13.4g} "
              f"{lim:13.4g} {within:>7s}  {worst}")


# --- profile --------------------------------------------------------------------------
def profile(prm, formulation: str | None = None) -> None:
    from highfid import ctq
    from highfid.formulation import DEFAULT
    SIM = importlib.import_module("highfid.simulate")
    settings = highfid.SolverSettings(formulation=formulation or DEFAULT)
    highfid.evaluate_ctqs(prm, settings)
    acc = {"integrate": 0.0, "signals": 0.0}
    run_states, signals = SIM.run_states, SIM.signals_from_states

    def timed(fn, key):
        def wrapper(*a, **k):
            c0 = time.process_time()
            try:
                return fn(*a, **k)
            finally:
                acc[key] += time.process_time() - c0
        return wrapper

    SIM.run_states = timed(run_states, "integrate")
    SIM.signals_from_states = timed(signals, "signals")
    try:
        c0 = time.process_time()
        highfid.evaluate_ctqs(prm, settings)
        total = time.process_time() - c0
        share = dict(acc)
        acc.update(integrate=0.0, signals=0.0)
        rows = phase_rows(prm, SIM, ctq, settings)
    finally:
        SIM.run_states, SIM.signals_from_states = run_states, signals
    print(f"\nprofile of the nominal design, formulation {settings.formulation}: evaluate_ctqs {total:.3f} s CPU = integration "
          f"{share['integrate'] / total:.0%}, signal re-evaluation {share['signals'] / total:.0%}, "
          f"CTQ extraction and the rest {1 - (share['integrate'] + share['signals']) / total:.0%}")
    print(f"{'run':20s} {'phase':16s} {'sim s':>6s} {'steps/s':>8s} {'iter/step':>9s} "
          f"{'err.rej':>7s} {'CPU s':>6s} {'us/step':>7s}")
    it_total = 0
    for run, phase, sim, cpu, d in rows:
        it_total += d["newton_iterations"]
        print(f"{run:20s} {phase:16s} {sim:6.2f} {d['steps'] / sim:8.0f} "
              f"{d['newton_iterations'] / max(d['steps'], 1):9.2f} "
              f"{d['error_rejected_steps']:7d} {cpu:6.3f} {1e6 * cpu / max(d['steps'], 1):7.2f}")
    per = kernel_costs(prm)
    spent = it_total * (per["rhs_jac"] + per["schur"])
    print(f"one right-hand side {per['rhs'] * 1e6:.2f} us, with the Jacobian "
          f"{per['rhs_jac'] * 1e6:.2f} us, one Schur solve {per['schur'] * 1e6:.2f} us; the "
          f"{it_total} Newton iterations above spend {spent:.3f} s in them "
          f"({spent / max(sum(r[3] for r in rows), 1e-9):.0%} of the phases' CPU; "
          f"Jacobian {it_total * (per['rhs_jac'] - per['rhs']):.3f} s, "
          f"Schur {it_total * per['schur']:.3f} s)")


def phase_rows(prm, SIM, ctq, base):
    """The three CTQ runs cut at their phase boundaries (``simulate`` + ``extend``), each
    phase with the settings ``evaluate_ctqs`` gives it (the ripple window at the ripple's
    tolerance, the neutral phases at the formulation's neutral step). The windows are at
    their shortest (none lengthened or moved)."""
    rip = ctq.ripple_settings(base)
    neu = base.neutral()
    f = base.phases()

    def pieces(sc, cuts, names, settings_for):
        res, out = None, []
        for a, b, name in zip([0.0] + cuts, cuts + [sc.t_end], names):
            st0 = dict(res.stats) if res is not None else {}
            sub = dataclasses.replace(sc, t_end=b)
            c0 = time.process_time()
            res = SIM.simulate(prm, sub, settings_for(name)) if res is None else \
                SIM.extend(res, sub, settings_for(name))
            cpu = time.process_time() - c0
            d = {k: res.stats[k] - st0.get(k, 0) for k in
                 ("steps", "newton_iterations", "error_rejected_steps")}
            out.append((sc.name, name, b - a, cpu, d))
        return out

    fw = S.forward_to_neutral(prm, f)
    ra, t1 = fw.meta["ripple_window"][0], fw.meta["loaded_end"]
    rev_s = 2.0 * np.pi / max(abs(fw.initial_motor_speed_rpm) * np.pi / 30.0, 1.0)
    ra = max(ra - 1.2 * rev_s, 0.5 * ra)          # as ctq.run_with_ripple_window
    t2 = fw.meta["neutral_start"]
    na = fw.meta["neutral_window"][0] - (fw.t_end - fw.meta["neutral_window"][0])
    rows = pieces(fw, [ra, t1, t2, na],
                  ["loaded", "ripple window", "destroke", "neutral settle", "neutral window"],
                  lambda name: rip if name == "ripple window" else
                  neu if name.startswith("neutral") else base)
    rv = S.reverse_to_neutral(prm, f)
    t1, t2 = rv.meta["loaded_end"], rv.meta["neutral_start"]
    na = rv.meta["neutral_window"][0] - (rv.t_end - rv.meta["neutral_window"][0])
    rows += pieces(rv, [t1, t2, na], ["loaded", "destroke", "neutral settle",
                                      "neutral window"],
                   lambda name: neu if name.startswith("neutral") else base)
    c0 = time.process_time()
    res = ctq.run_start(prm, base)                # ended after its peak, as evaluate_ctqs
    rows.append(("start", "to after the peak", res.scenario.t_end, time.process_time() - c0,
                 {k: res.stats[k] for k in ("steps", "newton_iterations",
                                            "error_rejected_steps")}))
    return rows


def kernel_costs(prm, n: int = 20000) -> dict:
    """Seconds per call of ``circuit.evaluate`` without and with the Jacobian and of
    ``integrator.newton_solve``, on the state of a loaded run."""
    from numba import njit

    from highfid import circuit as C
    from highfid import layout as L
    from highfid import integrator as I
    SIM = importlib.import_module("highfid.simulate")

    @njit(cache=False)
    def loop(y, u, P, n, jac, solve):
        f, dg, bk, ck, e, aux = C.workspace()
        dy = np.zeros(L.N_STATE)
        s_mat = np.zeros((I.N_RED, I.N_RED))
        ro = np.zeros(I.N_RED)
        acc = 0.0
        for k in range(n):
            y[L.THP] += 1e-4
            C.evaluate(y, u, P, f, dg, bk, ck, e, jac, aux)
            if solve:
                I.newton_solve(2e-5, f, dg, bk, ck, e, dy, s_mat, ro)
                acc += dy[0]
            acc += f[0]
        return acc

    sc = dataclasses.replace(S.ripple(prm), t_end=0.05)
    res = SIM.simulate(prm, sc)
    y = res.states[-1].copy()
    P = highfid.SolverSettings().packed(prm)
    u = np.zeros(L.N_INPUT)
    I.inputs_at(sc.inputs.table(), sc.t_end, u)
    out = {}
    for key, jac, solve in (("rhs", False, False), ("rhs_jac", True, False),
                            ("rhs_jac_schur", True, True)):
        loop(y.copy(), u, P, 10, jac, solve)
        c0 = time.process_time()
        loop(y.copy(), u, P, n, jac, solve)
        out[key] = (time.process_time() - c0) / n
    out["schur"] = max(out["rhs_jac_schur"] - out["rhs_jac"], 0.0)
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--designs", type=int, default=32, help="LHS designs besides nominal")
    ap.add_argument("--seed", type=int, default=7)
    ap.add_argument("--json", help="write the per-design CPU and CTQs here")
    ap.add_argument("--compare", help="a --json file of an earlier run (the old code)")
    ap.add_argument("--repeat", help="hst dataset repeat --out CSV: the repeatability")
    ap.add_argument("--profile", action="store_true", help="where the nominal design's time goes")
    ap.add_argument("--no-designs", action="store_true", help="only --profile")
    ap.add_argument("--formulation", help="the formulation --profile runs (default: the "
                    "default formulation)")
    ap.add_argument("--formulations", metavar="BEFORE,AFTER",
                    help="time both formulations of highfid.formulation on every design, "
                    "one after the other in this run (e.g. reference,fast), and compare")
    ap.add_argument("--boundary", type=int, default=0, metavar="N",
                    help="N designs on the faces and corners of the space instead of the "
                    "LHS designs")
    args = ap.parse_args(argv)
    highfid.evaluate_ctqs(highfid.Params.nominal())          # compile / load the cache
    items = boundary_items(args.boundary, args.seed) if args.boundary else \
        designs(args.designs, args.seed)
    if args.formulations:
        before, after = (f.strip() for f in args.formulations.split(","))
        rows = {before: [], after: []}
        for item in items:                 # interleaved: both see the same machine load
            for f in (before, after):
                rows[f] += time_designs([item], f)
        for f in (before, after):
            print_summary(summary(rows[f]), f"formulation {f}")
        compare(dict(rows=rows[before]), rows[after],
                repeatability(args.repeat) if args.repeat else {})
        slow = max(rows[before], key=lambda r: r["cpu_s"])
        fast = {r["label"]: r for r in rows[after]}[slow["label"]]
        print(f"slowest design under {before}: {slow['label']} {slow['cpu_s']:.3f} s, under "
              f"{after} {fast['cpu_s']:.3f} s ({slow['cpu_s'] / fast['cpu_s']:.2f}x)")
    elif not args.no_designs:
        rows = time_designs(items)
        print_summary(summary(rows), f"{highfid.__file__}")
        if args.json:
            Path(args.json).write_text(json.dumps(dict(tree=highfid.__file__, rows=rows)))
        if args.compare:
            compare(json.loads(Path(args.compare).read_text()), rows,
                    repeatability(args.repeat) if args.repeat else {})
    if args.profile:
        profile(highfid.Params.nominal(), args.formulation)
    return 0


if __name__ == "__main__":
    sys.exit(main())
