"""The Dask side of labelling: a client on an existing scheduler or a new local cluster
of single-threaded worker processes (``dask_client``), and running the designs of a
batch on it with a per-design wall-clock limit (``run_on_dask``, ``DesignTimeout``).

distributed is imported inside the functions: it takes a second to import, and the
``hst`` commands load this module before they know whether they will label anything.
"""
from __future__ import annotations

import contextlib
import logging
import os
import re
import time
from dataclasses import dataclass, field

import numpy as np

from highfid.specs import ParameterError

from .label import failed_record, warm_up, warm_up_design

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


class _OneLine(logging.Filter):
    """A record of distributed's with its traceback folded into its last line (a lost
    scheduler logs the client's failed reconnects with theirs; ``run_on_dask`` says what
    happened and how to resume)."""

    def filter(self, record: logging.LogRecord) -> bool:
        if record.exc_info and record.exc_info[1] is not None:
            exc = record.exc_info[1]
            record.msg = f"{record.getMessage()} {type(exc).__name__}: {exc}".strip()
            record.args, record.exc_info, record.exc_text = None, None, None
        return True


def quiet_distributed(level: int = logging.WARNING) -> None:
    """Keep distributed's INFO chatter (scheduler, nanny, worker start/stop) out of our
    log; its warnings and errors still show, one line each (``_OneLine``)."""
    for name in ["distributed", *list(logging.root.manager.loggerDict)]:
        if name.split(".")[0] in ("distributed", "tornado", "bokeh"):
            lg = logging.getLogger(name)
            lg.setLevel(level)
            if not any(isinstance(f, _OneLine) for f in lg.filters):
                lg.addFilter(_OneLine())


SCHEDULER_ADDRESS = re.compile(r"^(tcp|tls|ucx|inproc)://[^\s:/]+(:\d{1,5})?$")
"""A Dask scheduler's address: protocol, host and an optional port."""


def check_scheduler_address(address: str | None) -> None:
    """A ``ParameterError`` naming ``scheduler`` when ``address`` is not a scheduler's
    address (``tcp://HOST:PORT``); None (a local cluster) passes.

    >>> check_scheduler_address("tcp://10.0.0.5:8786")
    >>> check_scheduler_address("localhost:8786")
    Traceback (most recent call last):
    ...
    highfid.specs.ParameterError: scheduler = 'localhost:8786' is not a scheduler address; expected tcp://HOST:PORT
    """
    if address is not None and not SCHEDULER_ADDRESS.match(address):
        raise ParameterError("scheduler", f"= {address!r} is not a scheduler address; "
                             "expected tcp://HOST:PORT")


@contextlib.contextmanager
def dask_client(scheduler: str | None = None, n_workers: int | None = None):
    """A ``distributed.Client``: on ``scheduler`` or on a new local cluster."""
    from distributed import Client, LocalCluster

    quiet_distributed()
    if scheduler:
        try:
            client = Client(scheduler, timeout=CONNECT_TIMEOUT_S)
        except (OSError, TimeoutError) as exc:
            raise ParameterError("scheduler", f"= {scheduler!r}: cannot connect ({exc})") \
                from None
        try:
            client.wait_for_workers(1, timeout=CONNECT_TIMEOUT_S)
        except (TimeoutError, OSError):
            client.close()
            raise ParameterError("scheduler", f"= {scheduler!r}: the scheduler has no workers "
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
_EXECUTING: dict = {}
"""Worker side: the key of each design this process is executing -> its start on this
process's monotonic clock (set and cleared by ``_timed``, read by ``executing_for``)."""


def _timed(evaluator, *args):
    """Runs on a worker: ``evaluator(*args)``, its start noted for ``executing_for``. A
    design waiting in a worker's queue is not yet executing: its clock starts here."""
    from distributed import get_worker
    key = get_worker().get_current_task()
    _EXECUTING[key] = time.monotonic()
    try:
        return evaluator(*args)
    finally:
        _EXECUTING.pop(key, None)


def executing_for() -> dict:
    """Runs on a worker (``client.run``): seconds each design of this process has been
    executing, on the worker's own clock."""
    now = time.monotonic()
    return {key: now - t0 for key, t0 in list(_EXECUTING.items())}


@dataclass
class DesignTimeout:
    """The wall-clock limit of one design in a run.

    ``fixed_s`` (``--design-timeout S``) is a limit the user chose. Without it the limit
    is ``factor`` times the typical design time measured in this run on these workers:
    the wall time of the warm-up design (the data set's base design, labelled on every
    worker before the first batch: ``label.warm_up_design``), or the median wall time of
    the running batch's labelled designs once it has ``MIN_OBSERVED`` of them, whichever
    is longer. A loaded or slower machine makes both longer, so no fixed number of
    seconds decides whether a healthy design counts as hung."""

    fixed_s: float | None = None
    factor: float = 20.0
    reference_s: float | None = None
    walls: list = field(default_factory=list)

    MIN_OBSERVED = 3

    @property
    def adaptive(self) -> bool:
        return self.fixed_s is None

    def start_batch(self) -> None:
        self.walls = []

    def observe(self, rec: dict) -> None:
        """A design of the running batch was labelled (failed ones say nothing of the
        time a healthy design takes)."""
        if rec.get("status") == "ok" and rec.get("wall_s"):
            self.walls.append(float(rec["wall_s"]))

    def typical_s(self) -> float | None:
        median = float(np.median(self.walls)) if len(self.walls) >= self.MIN_OBSERVED else 0.0
        return max(self.reference_s or 0.0, median) or None

    def limit_s(self) -> float | None:
        """The limit now [s]; None: no limit (``fixed_s`` 0, or nothing measured)."""
        if not self.adaptive:
            return self.fixed_s or None
        typical = self.typical_s()
        return None if typical is None else self.factor * typical

    def describe(self) -> str:
        if not self.adaptive:
            return f"{self.fixed_s:g} s (--design-timeout)"
        return (f"{self.factor:g} x the typical design time ({self.typical_s() or 0:.3g} s: "
                f"warm-up design {self.reference_s or 0:.3g} s, median of the running "
                f"batch's {len(self.walls)} labelled designs)")

    def record(self) -> dict:
        """What a batch record keeps of the limit it ran under."""
        return {"rule": "fixed" if not self.adaptive else "factor x typical design time",
                "factor": None if not self.adaptive else self.factor,
                "warm_up_design_s": self.reference_s, "limit_s": self.limit_s()}


WARM_UP_DEADLINE_S = 900.0
"""Longest wait for the warm-up designs (a cold numba cache compiles in about a minute)."""


class SchedulerLost(GenerationError):
    """The Dask scheduler went away during a run: a fault of the environment (exit 1),
    not of the input; the journal keeps what was labelled."""


def warm_up_workers(client, base: dict, settings: dict | None,
                    timeout: DesignTimeout | None) -> None:
    """Before the first design: load (or compile) the kernels on every worker, so a cold
    numba cache counts against no design; with an adaptive timeout, label the base
    design on every worker at once, the longest wall time its reference."""
    if timeout is None or not timeout.adaptive:
        client.run(warm_up)
        return
    from distributed import wait
    workers = list(client.scheduler_info()["workers"])
    # one on each worker, but another takes it where that worker is lost meanwhile; a
    # deadline, so that a cluster that lost every worker does not wait for ever
    futs = [client.submit(warm_up_design, base, settings, workers=[w],
                          allow_other_workers=True, pure=False) for w in workers]
    try:
        done, _ = wait(futs, timeout=WARM_UP_DEADLINE_S)
    except TimeoutError:
        done = set()
    walls = [f.result() for f in done if f.status == "finished"]
    client.cancel([f for f in futs if f not in done])
    if not walls:
        raise GenerationError(f"no worker finished the warm-up design within "
                              f"{WARM_UP_DEADLINE_S:g} s (lost workers, or a cluster that "
                              "cannot run the model); nothing was labelled")
    timeout.reference_s = max(walls)
    log.info("warm-up design on %d workers: %s s; design timeout %s", len(workers),
             ", ".join(f"{w:.2f}" for w in walls), timeout.describe())


def run_on_dask(client, plan, space, todo, base, settings, evaluator, record,
                timeout: DesignTimeout | None = None) -> None:
    """Evaluate the designs ``todo`` of ``plan`` on the cluster of ``client``.

    Results are recorded as they finish and their futures released at once, so a worker
    restart never recomputes (or loses) a finished design. With ``timeout``, every POLL_S
    each worker reports how long its design has been executing (on its own clock, from
    the moment the design left the worker's queue); a design past the limit is
    cancelled, recorded 'failed' with a timeout error, and its worker process restarted
    by its nanny (a hung simulation cannot be interrupted otherwise) once the designs
    that worker finished are recorded; the other designs go on."""
    from distributed import wait
    from distributed.scheduler import KilledWorker

    futures = {}
    for i in todo:
        f = client.submit(_timed, evaluator, space.changes_for(plan.design(i)), base,
                          settings, pure=False, retries=0)
        futures[f] = plan.sample_ids[i]
    pending = set(futures)
    poll = POLL_S if timeout is not None else None

    def harvest(done) -> set:
        """Record the finished designs; return the futures whose result was lost with
        its worker after it finished (the scheduler computes it again: wait for it)."""
        again = set()
        for fut in done:
            if fut.status not in ("finished", "error", "cancelled"):
                again.add(fut)        # lost and being recomputed: one recomputation
                continue
            sid = futures.pop(fut)
            if fut.status == "finished":
                rec = fut.result()
                if timeout is not None:
                    timeout.observe(rec)
                record(sid, rec)
            elif fut.status != "cancelled":
                exc = fut.exception()
                if not isinstance(exc, KilledWorker):
                    raise GenerationError(f"batch {plan.batch}: design {sid} could not be "
                                          f"evaluated ({type(exc).__name__}: {exc}); the "
                                          "journal keeps every finished design, run again "
                                          "to resume")
                # the design killed every worker that tried it (a crash of the model)
                record(sid, failed_record(f"KilledWorker: {exc}"))
            fut.release()
        return again

    from concurrent.futures import CancelledError

    from distributed.comm.core import CommClosedError
    try:
        while pending:
            try:
                done, pending = wait(pending, timeout=poll, return_when="FIRST_COMPLETED")
            except TimeoutError:
                done = set()
            pending |= harvest(done)
            if timeout is not None and pending:
                _enforce_timeout(client, futures, pending, timeout, record, harvest)
            if client.status in ("closed", "closing"):
                raise CommClosedError("the client lost its scheduler")
    except (CommClosedError, OSError, CancelledError) as exc:   # cancelled: connection lost
        raise SchedulerLost(f"batch {plan.batch}: the Dask scheduler "
                            f"{getattr(client.scheduler, 'address', '')} was lost "
                            f"({type(exc).__name__}); the {plan.n - len(futures)} designs "
                            "labelled before are kept in the batch's journal: run the same "
                            "command again (with a scheduler that runs) to resume") from None
    finally:
        try:
            client.cancel(list(futures))
        except Exception:  # noqa: BLE001 - the scheduler is gone; nothing to cancel
            pass


def _enforce_timeout(client, futures, pending, timeout, record, harvest) -> None:
    """One look at the workers (``run_on_dask``): time out each design that has executed
    for longer than the limit, restart its worker."""
    limit = timeout.limit_s()
    if limit is None:
        return
    by_key = {f.key: f for f in pending}
    for addr, running in client.run(executing_for, on_error="return").items():
        if not isinstance(running, dict):             # a worker going away or restarting
            continue
        over = [(key, ran) for key, ran in running.items() if key in by_key and ran > limit]
        if not over:
            continue
        for key, ran in over:
            fut = by_key[key]
            pending.discard(fut)
            sid = futures.pop(fut)
            client.cancel(fut)
            record(sid, failed_record(
                f"timeout: the design ran for more than the {limit:.3g} s limit "
                f"({timeout.describe()}) on {addr}; its worker process was restarted", ran))
            log.warning("design %s: timed out after %.1f s on %s (limit %.3g s); restarting "
                        "that worker", sid, ran, addr, limit)
        # what finished before the restart is recorded, not thrown away with the worker
        finished = {f for f in pending if f.done()}
        pending.difference_update(finished)
        harvest(finished)
        try:
            client.restart_workers([addr], timeout=max(60.0, limit))
        except Exception as exc:                      # noqa: BLE001 - keep the batch going
            log.warning("restarting worker %s failed (%s: %s); the cluster goes on "
                        "without it", addr, type(exc).__name__, exc)
