"""``hst serve``: serve a registered surrogate over HTTP (``mlflow models serve`` run with
the project's environment, see ``pipelines.tracking.serve``)."""
from __future__ import annotations

import os

from pipelines.cli.main import UsageError


def add_serve_commands(sub) -> None:
    from pipelines.tracking.serve import DEFAULT_PORT
    from pipelines.cli.options import add_tracking_options
    p = sub.add_parser("serve", help="serve a registered surrogate over HTTP (MLflow)",
                       description="Run `mlflow models serve --env-manager local` on a "
                       "registered model with this project's interpreter and store. POST "
                       "{\"dataframe_records\": [{design parameter: value, ...}]} to "
                       "http://HOST:PORT/invocations; the answer holds the four CTQs.")
    p.add_argument("--model", default="champion", metavar="REF",
                   help="champion (default), @ALIAS, VERSION, models:/..., runs:/...")
    p.add_argument("--port", type=int, default=DEFAULT_PORT, help=f"port (default "
                   f"{DEFAULT_PORT})")
    p.add_argument("--host", default="127.0.0.1", help="address to listen on (default "
                   "127.0.0.1; 0.0.0.0 for every interface)")
    p.add_argument("--workers", type=int, default=1, help="server worker processes")
    add_tracking_options(p, no_tracking=False)
    p.set_defaults(func=run_serve)


def check_address(host: str, port: int) -> None:
    """UsageError for a host that does not resolve or a port another process holds: the
    server would otherwise fail in its own process, with its own traceback."""
    import socket
    try:
        infos = socket.getaddrinfo(host, port, type=socket.SOCK_STREAM)
    except socket.gaierror as exc:
        raise UsageError(f"--host = {host!r} does not resolve ({exc.strerror})") from None
    family, kind, proto, _, addr = infos[0]
    with socket.socket(family, kind, proto) as s:
        try:
            s.bind(addr)
        except OSError as exc:
            raise UsageError(f"--port = {port} on {host}: cannot listen there "
                             f"({exc.strerror}: another server holds it, or the address "
                             "is not this machine's)") from None


def run_serve(args) -> int:
    from pipelines.tracking import serve
    from pipelines.tracking import store as tracking
    if not 1 <= args.port <= 65535:
        raise UsageError(f"--port = {args.port} is out of range [1, 65535]")
    if not 1 <= args.workers <= 64:
        raise UsageError(f"--workers = {args.workers} is out of range [1, 64]")
    check_address(args.host, args.port)
    tracker = tracking.setup(args.tracking_uri, create=False)
    uri = serve.model_uri(args.model, tracker)
    argv, env = serve.serve_process(uri, tracker.uri, args.port, args.host, args.workers)
    print(f"serving {uri} from {tracker.uri} on http://{args.host}:{args.port}/invocations "
          "(Ctrl-C stops)", flush=True)
    os.execvpe(argv[0], argv, env)   # the server replaces this process (signals reach it)
