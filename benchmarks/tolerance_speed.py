"""CPU of a production-variation analysis (``hst tolerance``) against one full-model design,
measured in one run (issue 23: 10^6 units in less CPU than one full-model design).

    python benchmarks/tolerance_speed.py --model MODELS_DIR [--n 1000000] [--tolerances FILE]
        [--set pump_speed_rpm=710]

Prints the CPU seconds of ``pipelines.design.tolerance.analysis.analyse`` on N units (sampling, the
response surface fitted and checked on the model, the units, the Sobol ranking) and of the
full model's four CTQs at the same design, and their ratio; the model is loaded and
warmed (one prediction, one small analysis for the imports, the numba kernels
compiled) before either clock starts.
"""
import argparse
import time
import warnings

warnings.simplefilter("ignore")


def main():
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--model", required=True)
    p.add_argument("--n", type=int, default=1_000_000)
    p.add_argument("--tolerances", default="pipelines/example_tolerances.toml")
    p.add_argument("--set", action="append", default=["pump_speed_rpm=710"])
    a = p.parse_args()
    import pandas as pd

    from pipelines.cli.options import parse_assignments
    from pipelines.design import tolerance_file
    from pipelines.design.queries import design_center, load
    from pipelines.design.tolerance import analysis as T
    from pipelines.design.tolerance import full_model
    lm = load(a.model)
    center = design_center(lm, values=parse_assignments(a.set))
    tf = tolerance_file.read(a.tolerances)
    lm.model.predict(pd.DataFrame([center]))                       # warm
    full_model.full_model_units                                     # noqa: B018
    from dataset.label import evaluate_design
    from dataset.space import DesignSpace
    from pipelines.jobs.evaluation import base_params
    m = lm.info["manifest"]
    changes = DesignSpace.from_manifest(m).changes_for(center)
    evaluate_design(changes, base_params(m), m.get("solver_settings"))   # compile
    T.analyse(lm, tf, center, n=2000)                                   # imports
    t0 = time.process_time()
    res = T.analyse(lm, tf, center, n=a.n)
    t_sur = time.process_time() - t0
    t0 = time.process_time()
    rec = evaluate_design(changes, base_params(m), m.get("solver_settings"))
    t_full = time.process_time() - t0
    srf = res.info["surface"]
    print(f"analysis of {a.n:,} units: {t_sur:.2f} s CPU (response surface used: "
          f"{srf and srf['used']}, {srf and srf['model_evaluations']} model evaluations)")
    print(f"one full-model design ({rec['status']}): {t_full:.2f} s CPU")
    print(f"ratio analysis / full-model design: {t_sur / t_full:.3f}")


if __name__ == "__main__":
    main()
