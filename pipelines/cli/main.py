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
    return parser


OUTPUTS = {
    "sim": (("out", "--out", "file"), ("plot", "--plot", "file")),
    "sweep": (("out", "--out", "file"), ("plot", "--plot", "file")),
    "calibrate": (("out", "--out", "file"),),
    "train": (("out", "--out", "dir"),),
    "evaluate": (("csv", "--csv", "file"),),
    "report": (("out", "--out", "dir"),),
    "robust": (("out", "--out", "dir"), ("design_out", "--design-out", "file")),
    "query": (("out", "--out", "file"),),
    "sensitivity": (("out", "--out", "file"), ("plot", "--plot", "file")),
    "dataset repeat": (("out", "--out", "file"),),
    "dataset show": (("plot", "--plot", "file"),),
}
"""Output paths of each command (attribute, flag, file or directory), checked before the
command runs (``check_output``): bad output is found before the work, not after it."""


def check_output(path: str, flag: str, kind: str) -> None:
    """UsageError when ``path`` cannot be written as a ``kind`` ('file' or 'dir'): a file
    where a directory goes or the reverse, a file as a parent, no permission to write."""
    import tempfile
    from pathlib import Path
    p = Path(path)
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


def main(argv: list[str] | None = None) -> int:
    from dataset.cluster import GenerationError
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        command = " ".join(filter(None, (args.command, getattr(args, "dataset_command", None))))
        for attr, flag, kind in OUTPUTS.get(command, OUTPUTS.get(args.command, ())):
            value = getattr(args, attr, None)
            if isinstance(value, str) and value:
                check_output(value, flag, kind)
        rc = args.func(args)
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

