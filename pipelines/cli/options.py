"""Options several commands share: the design a command runs (``--design FILE``, a TOML
design file of ``highfid.design_file``, with ``--set NAME=VALUE`` changes on top, over the
calibrated nominal) and the MLflow store (``--tracking-uri``, ``--no-tracking``); and the
call of a library function whose option errors (``pipelines.jobs.options.OptionError``,
in the library's words) are reported with the command's flags (``call_library``)."""
from __future__ import annotations

from pipelines.cli.main import UsageError, in_flags

DESIGN_HELP = ("a design file (TOML of Params fields, see `hst params write`); fields "
               "left out keep the calibrated nominal")


def parse_sets(items: list[str] | None) -> dict:
    """``NAME=VALUE`` pairs into a dict of floats (names are checked by ``Params``)."""
    out = {}
    for item in items or []:
        if "=" not in item:
            raise UsageError(f"--set expects NAME=VALUE, got {item!r}")
        k, v = item.split("=", 1)
        try:
            out[k.strip()] = float(v)
        except ValueError:
            raise UsageError(f"--set {k.strip()}: value {v!r} is not a number") from None
    return out


def parse_assignments(items: list[str] | None, flag: str = "--set") -> dict[str, str]:
    """``["NAME=VALUE", ...]`` of a repeatable ``flag`` to ``{NAME: VALUE}`` (the values
    still text: the library reads them as numbers, naming the parameter)."""
    out = {}
    for it in items or []:
        if "=" not in it:
            raise UsageError(f"{flag} {it!r} must be NAME=VALUE")
        k, v = it.split("=", 1)
        out[k.strip()] = v.strip()
    return out


def add_design_arguments(p, set_help: str) -> None:
    """``--design FILE`` and the repeatable ``--set NAME=VALUE`` of a command."""
    p.add_argument("--design", metavar="FILE.toml", help=DESIGN_HELP)
    p.add_argument("--set", action="append", metavar="NAME=VALUE", default=[], help=set_help)


def design_params(args, calibrated: bool = True):
    """The ``Params`` of ``--design`` (default the nominal) with the ``--set`` changes."""
    import highfid
    base = highfid.Params.nominal(calibrated)
    if getattr(args, "design", None):
        base = highfid.Params.from_toml(args.design, base)
    return base.replace(**parse_sets(getattr(args, "set", None)))


def add_labelling_options(p, what: str) -> None:
    """``--workers``, ``--scheduler``, ``--json`` and ``--progress`` of a command that
    labels ``what`` on the full model (``hst tolerance --verify``, ``hst robust``)."""
    import argparse
    p.add_argument("--workers", type=int, default=None, metavar="W",
                   help=f"local Dask workers of {what} (default: one per core)")
    p.add_argument("--scheduler", metavar="tcp://HOST:PORT",
                   help=f"label {what} on the Dask cluster of this scheduler")
    p.add_argument("--json", action="store_true", help="print JSON")
    p.add_argument("--progress", action=argparse.BooleanOptionalAction, default=None,
                   help=f"progress bars of {what} (default: on a terminal)")


def add_tracking_options(p, no_tracking: bool = True) -> None:
    """``--tracking-uri`` (and ``--no-tracking``) of the commands that log to MLflow."""
    p.add_argument("--tracking-uri", metavar="URI",
                   help="MLflow store (default $MLFLOW_TRACKING_URI, else sqlite:///<cwd>/"
                   "mlruns.db)")
    if no_tracking:
        p.add_argument("--no-tracking", action="store_true", help="do not log to MLflow")


def add_command_group(sub, name: str, help: str, description: str):
    """``hst NAME ACTION``: a command whose actions are sub-commands (the action is
    required and stored as ``<name>_command``); returns the actions' subparsers."""
    p = sub.add_parser(name, help=help, description=description)
    actions = p.add_subparsers(dest=f"{name}_command", metavar="ACTION")
    actions.required = True
    return actions


def call_library(function, flags: dict | None, *args, **kw):
    """``function(*args, **kw)``, a command's one library call: an error in the library's
    words it raises (``highfid.specs.ParameterError``, ``OptionError``) becomes a
    ``UsageError`` naming the command's flags (``flag_of``)."""
    from highfid.specs import ParameterError
    try:
        return function(*args, **kw)
    except ParameterError as exc:             # OptionError too
        raise UsageError(in_flags(exc, flags=flags)) from None
