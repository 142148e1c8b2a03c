"""The ``hst`` command line: one sub-command per stage, each in its own module.

Every ``pipelines/cmd_*.py`` module exposes ``register(subparsers)``, which adds its
sub-command(s) and sets ``func`` on the parsed arguments. Bad input is reported as
``hst: error: ...`` with exit code 2 and no traceback.
"""
from __future__ import annotations

import argparse
import importlib
import pkgutil
import sys

import pipelines


class UsageError(Exception):
    """Bad input from the user: reported without a traceback, exit code 2."""


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="hst", description="Hydrostatic transmission design toolkit: high-fidelity "
        "simulation, CTQs, data sets, surrogates and reports.")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    sub.required = True
    for mod in sorted(m.name for m in pkgutil.iter_modules(pipelines.__path__)
                      if m.name.startswith("cmd_")):
        importlib.import_module(f"pipelines.{mod}").register(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        rc = args.func(args)
    except (UsageError, ValueError) as exc:
        print(f"hst: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("hst: interrupted", file=sys.stderr)
        return 130
    return int(rc or 0)


if __name__ == "__main__":
    # run the imported module's main, so that ``python -m pipelines.cli`` catches the same
    # UsageError class the commands raise (this file runs as __main__, a second copy)
    from pipelines.cli import main as _main
    sys.exit(_main())
