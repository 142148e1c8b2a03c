"""``hst explore``: the design explorer in the browser, on 127.0.0.1.

Move a design parameter and see every CTQ with its 95 % interval and the model that
answered it, one-at-a-time curves, a map of two parameters with the 30 psi contour;
check the design on the full model in the background; save and load design files.
"""
from __future__ import annotations

import sys

from pipelines.cli.main import UsageError
from pipelines.cli.options import add_tracking_options

DEFAULT_PORT = 8050


def add_explore_commands(sub) -> None:
    p = sub.add_parser("explore", help="the design explorer in the browser",
                       description=__doc__.split("\n\n")[1])
    p.add_argument("--model", default="champion", metavar="REF|DIR",
                   help="champion (default), @ALIAS, VERSION, models:/..., or a saved model "
                   "directory (e.g. runs/default/models/champion)")
    p.add_argument("--design", metavar="FILE.toml",
                   help="open at this design file's design (default: the space's nominal)")
    p.add_argument("--tolerances", metavar="FILE.toml",
                   help="a tolerance file (`hst tolerance` format, e.g. "
                   "pipelines/example_tolerances.toml): the page's tolerance view")
    p.add_argument("--port", type=int, default=DEFAULT_PORT,
                   help=f"port on 127.0.0.1 (default {DEFAULT_PORT})")
    add_tracking_options(p, no_tracking=False)
    p.set_defaults(func=run_explore)


def run_explore(args) -> int:
    if not 1024 <= args.port <= 65535:
        raise UsageError(f"--port = {args.port} is out of range: an integer in [1024, 65535]")
    from pipelines.cli.serve import check_address
    check_address("127.0.0.1", args.port)
    from pipelines.explorer.app import build_app
    from pipelines.explorer.session import Session
    session = Session.open(args.model, args.tracking_uri, args.tolerances)
    design = None
    if args.design:
        from highfid.design_file import read_text
        design = session.read_design_file(read_text(args.design), args.design)
    app = build_app(session, design)
    print(f"design explorer of {session.loaded.label}: http://127.0.0.1:{args.port}/ "
          "(Ctrl-C stops it)", flush=True)
    import signal
    signal.signal(signal.SIGTERM, lambda *_: sys.exit(0))   # a terminated server cleans up
    try:
        app.run(host="127.0.0.1", port=args.port, debug=False)
    finally:
        session.close()
    return 0
