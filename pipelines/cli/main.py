"""The ``hst`` command line: one sub-command per stage, each in its own module.

Every module of ``COMMAND_MODULES`` exposes ``add_<module>_commands(subparsers)``, which
adds its sub-command(s) and sets ``func`` on the parsed arguments.

Exit codes, the same for every command (``EXIT_CODES``): 0 the work is done; 1 a fault of
the environment (a full disk, a lost Dask scheduler, a store or server that failed) or
an answer the full model did not confirm; 2 bad input (reported as ``hst: error: ...``
naming the input, its value and what is allowed, with no traceback); 75 another run
holds the data set or model directory (try again later); 130 interrupted.
"""
from __future__ import annotations

import argparse
import importlib
import os
import sys

COMMAND_MODULES = ("ctq", "dataset", "evaluate", "explore", "params", "pipeline", "query",
                   "report", "robust", "run", "serve", "sim", "sweep", "tolerance", "train")
"""The modules of ``pipelines.cli`` that add sub-commands, in the order of ``hst --help``."""


DONE, ENVIRONMENT, BAD_INPUT, LOCKED, INTERRUPTED = 0, 1, 2, 75, 130
EXIT_CODES = {DONE: "done", ENVIRONMENT: "a fault of the environment, or an answer the full "
              "model did not confirm", BAD_INPUT: "bad input", LOCKED: "locked by another "
              "run", INTERRUPTED: "interrupted"}
ENVIRONMENT_ERRNO = (28, 27, 122, 5)
"""ENOSPC, EFBIG (a file over ``ulimit -f``), EDQUOT, EIO: the disk, not the input."""


class UsageError(Exception):
    """Bad input from the user: reported without a traceback, exit code 2."""


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="hst", description="Hydrostatic transmission design toolkit: high-fidelity "
        "simulation, CTQs, data sets, surrogates and reports.",
        epilog="exit codes: " + "; ".join(f"{k} {v}" for k, v in EXIT_CODES.items()))
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    sub.required = True
    for mod in COMMAND_MODULES:
        getattr(importlib.import_module(f"pipelines.cli.{mod}"), f"add_{mod}_commands")(sub)
    for command, outs in OUTPUTS.items():       # every file output: --force to overwrite
        if any(kind == "file" for _, _, kind in outs):
            p = _subparser(sub, command)
            if p is not None and "--force" not in p._option_string_actions:
                p.add_argument("--force", action="store_true",
                               help="overwrite an output file that exists")
    return parser


def _subparser(sub, command: str):
    """The parser of ``command`` ("dataset repeat": a nested one)."""
    p = sub.choices.get(command.split()[0])
    for word in command.split()[1:]:
        if p is None:
            return None
        nested = [a for a in p._actions if isinstance(a, argparse._SubParsersAction)]
        p = nested[0].choices.get(word) if nested else None
    return p


OUTPUTS = {
    "sim": (("out", "--out", "file"), ("plot", "--plot", "file")),
    "sweep": (("out", "--out", "file"), ("plot", "--plot", "file")),
    "calibrate": (("out", "--out", "file"),),
    "train": (("out", "--out", "dir"),),
    "evaluate": (("csv", "--csv", "file"),),
    "report": (("out", "--out", "dir"),),
    "robust": (("out", "--out", "dir"),),
    "query": (("out", "--out", "file"),),
    "sensitivity": (("out", "--out", "file"), ("plot", "--plot", "file")),
    "dataset repeat": (("out", "--out", "file"),),
    "dataset show": (("plot", "--plot", "file"),),
    "tolerance": (("out", "--out", "dir"), ("samples_out", "--samples-out", "file")),
}
"""Output paths of each command (attribute, flag, file or directory), checked before the
command runs (``check_output``): bad output is found before the work, not after it."""


def check_output(path: str, flag: str, kind: str, force: bool = False) -> None:
    """UsageError when ``path`` cannot be written as a ``kind`` ('file' or 'dir'): a file
    where a directory goes or the reverse, a file as a parent, no permission to write, a
    file that exists (without ``force``)."""
    import tempfile
    from pathlib import Path
    p = Path(path)
    if kind == "file" and p.is_file() and not force:
        raise UsageError(f"{flag} = {path} exists; give --force to overwrite it")
    if kind == "dir" and p.exists() and not p.is_dir():
        raise UsageError(f"{flag} = {path}: a file is there; a directory is written there")
    if kind == "file" and p.is_dir():
        raise UsageError(f"{flag} = {path} is a directory; give a file name")
    anc = p if kind == "dir" and p.is_dir() else p.parent
    while not anc.exists() and anc != anc.parent:
        anc = anc.parent
    if not anc.is_dir():
        raise UsageError(f"{flag} = {path}: {anc} is a file, not a directory")
    try:
        fd, probe = tempfile.mkstemp(dir=anc, prefix=".hst-write-probe-")
        os.close(fd)
        os.unlink(probe)
    except OSError as exc:
        raise UsageError(f"{flag} = {path}: cannot write in {anc} ({exc.strerror})") from None


MAX_WORKERS = 4096


def check_shared_options(args) -> None:
    """The options many commands share, checked alike wherever they appear (the server's
    own ``--workers``, its process count, has its own range)."""
    w = getattr(args, "workers", None)
    if w is not None and args.command != "serve" and not 1 <= w <= MAX_WORKERS:
        raise UsageError(f"--workers = {w} is out of range: an integer in [1, "
                         f"{MAX_WORKERS}] (worker processes)")
    seed = getattr(args, "seed", None)
    if isinstance(seed, int) and not 0 <= seed < 2 ** 63:
        raise UsageError(f"--seed = {seed} is out of range: 0 to 2^63 - 1")


def flag_of(option: str, flags: dict | None = None) -> str:
    """The flag of a library option: ``flags[option]``, else ``--`` and the option's name
    with dashes (``sobol_n`` -> ``--sobol-n``); a name that already is a flag stays."""
    if option.startswith("--"):
        return option
    return (flags or {}).get(option, "--" + option.replace("_", "-"))


def in_flags(exc, args=None, flags: dict | None = None) -> str:
    """The message of a library error in the library's words (``ParameterError``,
    ``OptionError``) with each parameter it names called by its flag (``flag_of`` with
    ``flags``): every one, or with ``args`` only those that are options of the parsed
    command (attributes of ``args``); the others keep their names."""
    from pipelines.jobs.options import OptionError
    names = exc.names if isinstance(exc, OptionError) else (exc.parameter,)
    words = {n: flag_of(n, flags) for n in names if args is None or hasattr(args, n)}
    if isinstance(exc, OptionError):
        return exc.worded(words)
    return exc.named(words[exc.parameter]) if exc.parameter in words else str(exc)


def main(argv: list[str] | None = None) -> int:
    from dataset.cluster import GenerationError
    from highfid.specs import ParameterError
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        command = " ".join(filter(None, (args.command, getattr(args, "dataset_command", None))))
        check_shared_options(args)
        for attr, flag, kind in OUTPUTS.get(command, OUTPUTS.get(args.command, ())):
            value = getattr(args, attr, None)
            if isinstance(value, str) and value:
                check_output(value, flag, kind, bool(getattr(args, "force", False)))
        rc = args.func(args)
    except ParameterError as exc:    # the library's words, its options called by their flags
        print(f"hst: error: {in_flags(exc, args)}", file=sys.stderr)
        return BAD_INPUT
    except (UsageError, ValueError, TypeError) as exc:
        print(f"hst: error: {exc}", file=sys.stderr)
        return BAD_INPUT
    except GenerationError as exc:   # lost scheduler, damaged batches: the environment
        print(f"hst: error: {exc}", file=sys.stderr)
        return ENVIRONMENT
    except BrokenPipeError:      # `hst ... | head`: the reader has all it wanted
        sys.stdout = open(os.devnull, "w")
        return 0
    except OSError as exc:       # a path that cannot be read or written: named in exc
        print(f"hst: error: {exc.strerror or exc}: {exc.filename or ''}".rstrip(": "),
              file=sys.stderr)
        return ENVIRONMENT if exc.errno in ENVIRONMENT_ERRNO else BAD_INPUT
    except KeyboardInterrupt:
        print("hst: interrupted", file=sys.stderr)
        return 130
    return int(rc or 0)

