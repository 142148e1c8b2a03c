"""``hst params show`` (the parameter catalogue, of the nominal or a design file) and
``hst params write FILE`` (a commented design file to start from)."""
from __future__ import annotations

from pipelines.cli.options import add_command_group

import argparse
import json
import sys
from pathlib import Path

from pipelines.cli.main import UsageError


def add_params_commands(sub) -> None:
    ps = add_command_group(sub, "params", help="the parameter catalogue and design files",
                           description="Every Params field with its value, unit, allowed range, "
                           "description and paper equation; design files (TOML) to keep a "
                           "unit's parameters beside its drawings.")
    s = ps.add_parser("show", help="print the catalogue (of the nominal or a design file)",
                      formatter_class=argparse.ArgumentDefaultsHelpFormatter)
    s.add_argument("--design", metavar="FILE.toml", help="show this design file's values "
                   "(fields it changes are marked *)")
    s.add_argument("--json", action="store_true", help="print the catalogue as JSON")
    s.set_defaults(func=run_show)
    w = ps.add_parser("write", help="write a commented design file to start from")
    w.add_argument("file", metavar="FILE.toml")
    w.add_argument("--design", metavar="FILE.toml", help="write this design (completed with "
                   "the nominal) instead of the nominal")
    w.add_argument("--name", default=None, help="the design's name in the file")
    w.add_argument("--force", action="store_true", help="overwrite an existing file")
    w.set_defaults(func=run_write)


def _design(args):
    """(the calibrated nominal, the design of ``--design``)."""
    import highfid

    from pipelines.cli.options import design_params
    return highfid.Params.nominal(), design_params(args)


def run_show(args) -> int:
    from highfid import catalogue
    nominal, prm = _design(args)
    rows = catalogue.rows(prm)
    changed = {r["name"] for r in rows if r["value"] != getattr(nominal, r["name"])}
    if args.json:
        json.dump({"design": args.design, "changed": sorted(changed), "params": rows},
                  sys.stdout, indent=1)
        print()
        return 0
    print(catalogue.format_catalogue(rows, changed))
    what = f"{args.design}: {len(changed)} field(s) changed (*)" if args.design else \
        "the calibrated nominal design"
    print(f"\n{len(rows)} parameters; {what}. SI unless the name says; "
          "'M2.k' is MODEL.md section 2 item k.")
    return 0


def run_write(args) -> int:
    from highfid import design_file
    out = Path(args.file)
    if out.suffix != ".toml":
        raise UsageError(f"FILE = {args.file}: a design file ends in .toml")
    if out.exists() and not args.force:
        raise UsageError(f"FILE = {args.file} exists; --force overwrites it")
    from pipelines.cli.main import check_output
    check_output(args.file, "FILE", "file")
    _, prm = _design(args)
    name = args.name or (Path(args.design).stem if args.design else "nominal")
    design_file.write(prm, out, name)
    print(f"design file written to {out} ({len(list(prm))} fields; edit it, check it with "
          f"`hst params show --design {out}`)")
    return 0
