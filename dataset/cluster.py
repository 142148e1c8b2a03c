"""The Dask side of labelling: a client on an existing scheduler or a new local cluster
of single-threaded worker processes (``dask_client``), and running the designs of a
batch on it with a per-design wall-clock limit (``run_on_dask``).

distributed is imported inside the functions: it takes a second to import, and the
``hst`` commands load this module before they know whether they will label anything.
"""
from __future__ import annotations

import contextlib
import logging
import os
import time

from .label import evaluate_design, failed_record, warm_up

log = logging.getLogger("dataset.generate")

WORKER_ENV = {"NUMBA_NUM_THREADS": "1", "OMP_NUM_THREADS": "1", "MKL_NUM_THREADS": "1",
              "OPENBLAS_NUM_THREADS": "1"}

CONNECT_TIMEOUT_S = 20.0

POLL_S = 0.5
"""Interval [s] at which a run with a design timeout looks at what its workers run."""


class GenerationError(RuntimeError):
    """The run cannot go on (cluster lost, broken worker environment); nothing that was
    journalled is lost, and running again resumes."""


def cores() -> int:
    """Cores this process may run on (the default number of local workers)."""
    try:
        return len(os.sched_getaffinity(0)) or 1
    except AttributeError:  # not Linux
        return os.cpu_count() or 1


def pin_worker_threads() -> None:
    """One numba/BLAS thread per worker process (inherited by the workers we start)."""
    os.environ.update(WORKER_ENV)
    try:
        import dask
        dask.config.set({"distributed.nanny.pre-spawn-environ": dict(WORKER_ENV)})
    except Exception:  # noqa: BLE001 - older dask without the key: env vars suffice
        pass


def quiet_distributed(level: int = logging.WARNING) -> None:
    """Keep distributed's INFO chatter (scheduler, nanny, worker start/stop) out of our
    log; its warnings and errors still show."""
    for name in list(logging.root.manager.loggerDict):
        if name.split(".")[0] in ("distributed", "tornado", "bokeh"):
            logging.getLogger(name).setLevel(level)


@contextlib.contextmanager
def dask_client(scheduler: str | None = None, n_workers: int | None = None):
    """A ``distributed.Client``: on ``scheduler`` or on a new local cluster."""
    from distributed import Client, LocalCluster

    quiet_distributed()
    if scheduler:
        try:
            client = Client(scheduler, timeout=CONNECT_TIMEOUT_S)
        except (OSError, TimeoutError) as exc:
            raise ValueError(f"--scheduler = {scheduler!r}: cannot connect ({exc})") from None
        try:
            client.wait_for_workers(1, timeout=CONNECT_TIMEOUT_S)
        except (TimeoutError, OSError):
            client.close()
            raise ValueError(f"--scheduler = {scheduler!r}: the scheduler has no workers "
                             f"(waited {CONNECT_TIMEOUT_S:g} s)") from None
        try:
            yield client
        finally:
            client.close()
        return
    pin_worker_threads()
    n = n_workers or cores()
    cluster = LocalCluster(n_workers=n, threads_per_worker=1, processes=True,
                           host="127.0.0.1", dashboard_address=":0",
                           silence_logs=logging.ERROR)
    client = Client(cluster)
    try:
        yield client
    finally:
        client.close()
        cluster.close()


# --- the designs of a batch ----------------------------------------------------------------
def run_on_dask(client, plan, space, todo, base, settings, evaluator, record,
                 timeout: float | None = None) -> None:
    """Evaluate the designs ``todo`` of ``plan`` on the cluster of ``client``.

    With ``timeout`` [s], every POLL_S the scheduler's view of what each worker processes
    gives the time a design started (the first of a worker's designs it saw: a worker
    runs one at a time); a design past the limit is cancelled, recorded 'failed' with a
    timeout error, and its worker process restarted by its nanny (a hung simulation
    cannot be interrupted otherwise); the other designs go on."""
    from distributed import wait
    from distributed.scheduler import KilledWorker

    if timeout and evaluator is evaluate_design:
        # compile (or load) the kernels on every worker first: a cold numba cache takes
        # tens of seconds on a loaded machine, which is no design's fault
        client.run(warm_up)
    futures = {}
    for i in todo:
        f = client.submit(evaluator, space.changes_for(plan.design(i)), base, settings,
                          pure=False, retries=0)
        futures[f] = plan.sample_ids[i]
    pending = set(futures)
    started: dict = {}                                # key -> (first seen running, worker)
    try:
        while pending:
            try:
                done, pending = wait(pending, timeout=POLL_S if timeout else None,
                                     return_when="FIRST_COMPLETED")
            except TimeoutError:
                done = set()
            for fut in done:
                sid = futures[fut]
                if fut.status == "finished":
                    record(sid, fut.result())
                    continue
                if fut.status == "cancelled":
                    continue
                exc = fut.exception()
                if isinstance(exc, KilledWorker):
                    # the design killed every worker that tried it (a crash of the model)
                    record(sid, failed_record(f"KilledWorker: {exc}"))
                    continue
                raise GenerationError(f"batch {plan.batch}: design {sid} could not be "
                                      f"evaluated ({type(exc).__name__}: {exc}); the journal "
                                      "keeps every finished design, run again to resume")
            if timeout and pending:
                _enforce_timeout(client, futures, pending, started, timeout, record)
    finally:
        client.cancel(list(futures))


def _enforce_timeout(client, futures, pending, started, timeout, record) -> None:
    """One look at the workers (``run_on_dask``): time out the design a worker has run
    for longer than ``timeout``, restart that worker."""
    now = time.monotonic()
    running = {}
    for addr, keys in client.processing().items():
        for key in keys:
            running[key] = addr
    for key in list(started):                         # moved or finished: forget
        if running.get(key) != started[key][1]:
            del started[key]
    for key, addr in running.items():
        started.setdefault(key, (now, addr))
    by_key = {f.key: f for f in pending}
    first = {}                                        # the design each worker runs now
    for key, (t, addr) in started.items():
        if key in by_key and (addr not in first or t < started[first[addr]][0]):
            first[addr] = key
    for addr, key in first.items():
        ran = now - started[key][0]
        if ran <= timeout:
            continue
        fut = by_key[key]
        pending.discard(fut)
        client.cancel(fut)
        record(futures[fut], failed_record(
            f"timeout: the design ran for more than the {timeout:g} s limit "
            f"(--design-timeout) on {addr}; its worker process was restarted", ran))
        log.warning("design %s: timed out after %.1f s on %s; restarting that worker",
                    futures[fut], ran, addr)
        try:
            client.restart_workers([addr], timeout=max(60.0, timeout))
        except Exception as exc:                      # noqa: BLE001 - keep the batch going
            log.warning("restarting worker %s failed (%s: %s); the cluster goes on "
                        "without it", addr, type(exc).__name__, exc)
        for k in [k for k, (_, a) in started.items() if a == addr]:
            del started[k]
