"""``hst ctq`` (the four CTQs of one design) and ``hst calibrate`` (fit to table 4)."""
from __future__ import annotations

import argparse
import json
import sys

from pipelines.cli.options import add_design_arguments, design_params


def add_ctq_commands(sub) -> None:
    p = sub.add_parser(
        "ctq", help="the four CTQs of one design (high-fidelity)",
        description="Run the CTQ scenarios of MODEL.md section 4 on the calibrated nominal "
        "design with the given changes and print neutral_pressure_fn_psi, "
        "neutral_pressure_rn_psi, starting_torque_nm and torque_ripple_pct.",
        formatter_class=argparse.ArgumentDefaultsHelpFormatter)
    add_design_arguments(p, "override a Params field, e.g. --set pump_speed_rpm=710; "
                         "repeatable")
    p.add_argument("--json", action="store_true",
                   help="print JSON: the four CTQ names, params and wall_s")
    p.add_argument("--no-strict", action="store_true",
                   help="report unsettled CTQs with <name>_settled = false instead of failing")
    p.set_defaults(func=run_ctq)
    c = sub.add_parser(
        "calibrate", help="fit the nominal design to the paper's table 4",
        description="Fit the centring spring's mechanical null (servo_null_offset) and the "
        "motor friction level (motor_coulomb_torque, the breakaway torque at its fixed "
        "ratio) to the averaged neutral-pressure tests of the paper's table 4 (shipped "
        "with the package, highfid/data/neutral_pressure_tests.csv; --tests FILE for your "
        "own), cross-validate (the level "
        "fitted on one speed predicts the other) and write highfid/data/calibration.json, "
        "which Params.nominal() reads. Prints both tables.")
    c.add_argument("--tests", metavar="FILE.csv",
                   help="your own neutral-pressure tests: a CSV with the columns of the "
                   "packaged table 4 (case, pump_speed_rpm, load_pressure_psi, test_avg_psi, "
                   "paper_model_f_to_n_psi, paper_model_r_to_n_psi); default: the paper's")
    c.add_argument("--check", action="store_true",
                   help="do not fit: print the table of the current calibrated nominal")
    c.add_argument("--design", metavar="FILE.toml", help="fit this design (a design file; "
                   "its values of the fitted fields are the start); needs --out")
    c.add_argument("--out", help="write the record here instead of the package file; with "
                   "--design, a .toml name writes the calibrated design file")
    c.set_defaults(func=run_calibrate)


def run_ctq(args) -> int:
    import highfid
    prm = design_params(args)
    res = highfid.evaluate_ctqs(prm, strict=not args.no_strict)
    if args.json:
        out = {k: res[k] for k in res if k != "wall_s"}
        out["params"] = prm.to_dict()
        out["wall_s"] = res["wall_s"]
        json.dump(out, sys.stdout, indent=2)
        print()
    else:
        for k in highfid.CTQ_NAMES:
            flag = "" if res.get(f"{k}_settled", True) else "   (NOT SETTLED)"
            print(f"{k:<26} {res[k]:10.3f}{flag}")
        print(f"{'wall_s':<26} {res['wall_s']:10.2f}")
    return 0


def run_calibrate(args) -> int:
    from highfid import calibration as K
    if args.design and not args.check and not args.out:
        raise ValueError("--design: give --out FILE (.toml for the calibrated design file); "
                         "the package calibration belongs to the nominal design")
    tests = K.load_tests(args.tests) if args.tests else K.load_tests()
    base = design_params(args, calibrated=False) if args.design else None
    if args.check:
        rec = K.check(tests, base)
    else:
        print("fitting", ", ".join(K.FITTED), "to table 4 ...", flush=True)
        rec = K.calibrate(tests, base=base)
        path = write_calibration(args, base, rec)
        print()
        for n, v in rec["fitted"].items():
            print(f"{n:<24} {v['value']:.6g} {v['unit']}   (start {v['initial']:.6g})")
    print(K.format_table4(rec["table"]))
    print()
    print(K.format_cross_validation(rec["cross_validation"]))
    if not args.check:
        print(f"written to {path}")
    return 0


def write_calibration(args, base, rec: dict):
    """The fitted record written: a calibrated design file (``--design`` with a .toml
    ``--out``) or the record (the package's, or ``--out``)."""
    from highfid import calibration as K
    from highfid import design_file
    if args.design and args.out.endswith(".toml"):
        fitted = base.replace(**{n: v["value"] for n, v in rec["fitted"].items()})
        return design_file.write(fitted, args.out, name=f"{args.design} calibrated")
    return K.write(rec, args.out)
