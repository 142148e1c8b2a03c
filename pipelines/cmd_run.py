"""``hst run``: the main job on embedded defaults (what ``make run`` does)."""
from __future__ import annotations

import os


def register(sub) -> None:
    p = sub.add_parser("run", help="the main job on embedded defaults (make run)",
                       description="Run the main job: at this stage the paper's validation "
                       "scenario, written to out/validation.parquet with its figure.")
    p.add_argument("--outdir", default="out", help="folder for the outputs")
    p.set_defaults(func=run)


def run(args) -> int:
    from pipelines import cmd_sim
    os.makedirs(args.outdir, exist_ok=True)
    ns = type("A", (), dict(scenario="validation", set=[], per_piston=False, dt=None,
                            json=False, out=os.path.join(args.outdir, "validation.parquet"),
                            plot=os.path.join(args.outdir, "validation.png")))()
    return cmd_sim.run(ns)
