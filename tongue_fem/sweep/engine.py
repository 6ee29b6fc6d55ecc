"""The sweep engine on dask.distributed: where the points run and how their outcomes come back.

``scheduler``:

* ``None`` or ``"local"``: a LocalCluster of ``workers`` worker processes on this machine (default:
  the cores this process may use, at most one per point), one thread each, on the loopback
  interface (its status page on a free loopback port: `client.dashboard_link`); closed at the end;
* an address such as ``"tcp://host:8786"``: a scheduler the user already runs (``dask scheduler``
  + ``dask worker``, or dask-jobqueue on SLURM/PBS); its workers must see the same file system
  (the scene file and DIR) and should run one thread each (``--nthreads 1``);
* a ``distributed.Client`` or a cluster object (notebooks, tests): used as it is, not closed.

A LocalCluster's worker processes get ``NUMBA_NUM_THREADS``, ``OMP_NUM_THREADS``,
``MKL_NUM_THREADS`` and ``OPENBLAS_NUM_THREADS`` = ``threads`` (default 1) in their environment
before they import numba or numpy (unless ``threads`` is None: then they inherit this process's
environment). Its scheduler gives each worker one point at a time
(``distributed.scheduler.worker-saturation`` = 1.0) and fails a point the first time its worker
dies while running it (``allowed-failures`` = 0; the point's row says ``crashed``; rerunning the
sweep retries it); its workers ignore SIGINT, so a Ctrl-C in the terminal stops the driver, which
cancels the points in flight and closes the cluster. A scheduler given by address keeps its own
configuration.
"""
from __future__ import annotations

import os
from contextlib import contextmanager

__all__ = ["local_cluster", "open_client", "map_points", "worker_environment", "default_workers"]


def worker_environment(threads: int | None = 1) -> dict:
    """Environment variables for the worker processes: the numba/BLAS/OpenMP thread counts."""
    if threads is None:
        return {}
    n = str(max(1, int(threads)))
    return {"NUMBA_NUM_THREADS": n, "OMP_NUM_THREADS": n, "MKL_NUM_THREADS": n, "OPENBLAS_NUM_THREADS": n}


def default_workers(n_points: int | None = None, threads: int | None = 1) -> int:
    """Worker processes for a LocalCluster: usable cores // threads, at most one per point, >= 1."""
    try:
        cores = len(os.sched_getaffinity(0))
    except AttributeError:  # not Linux
        cores = os.cpu_count() or 1
    n = max(1, cores // max(1, threads or 1))
    if n_points:
        n = min(n, n_points)
    return max(1, n)


def local_cluster(workers: int, threads: int | None = 1):
    """A LocalCluster of ``workers`` single-threaded worker processes set up for sweeps (see module)."""
    import dask
    from distributed import LocalCluster

    with dask.config.set({"distributed.scheduler.allowed-failures": 0,
                          "distributed.scheduler.worker-saturation": 1.0}):
        return LocalCluster(n_workers=int(workers), threads_per_worker=1, processes=True, host="127.0.0.1",
                            dashboard_address=":0", silence_logs=False, env=worker_environment(threads))


@contextmanager
def open_client(scheduler=None, workers: int | None = None, threads: int | None = 1, n_points: int | None = None):
    """Yield a ``distributed.Client`` for ``scheduler`` (see the module docstring); close what was opened."""
    from distributed import Client

    if isinstance(scheduler, Client):
        yield scheduler
        return
    if scheduler is None or scheduler == "local":
        n = int(workers) if workers else default_workers(n_points, threads)
        cluster = local_cluster(n, threads)
        try:
            with Client(cluster, set_as_default=False) as client:
                client.register_plugin(_driver_owns_ctrl_c(), name="tongue-sweep-sigint")
                try:
                    yield client
                finally:  # the cluster closes next (a SIGTERM, a Ctrl-C or the end of the sweep)
                    _mute_workers(client)
        finally:
            cluster.close()
        return
    from .grid import GridError

    if isinstance(scheduler, str) and "://" not in scheduler and ":" not in scheduler:
        raise GridError(f"--scheduler {scheduler!r}: give 'local' or a scheduler address such as tcp://host:8786")
    try:  # an address or a cluster object
        client = Client(scheduler, set_as_default=False)
    except (OSError, TimeoutError) as exc:
        raise GridError(f"--scheduler {scheduler}: cannot connect to the scheduler ({type(exc).__name__}: {exc})") from exc
    with client:
        yield client


def _driver_owns_ctrl_c():
    """A worker plugin: local workers (in the terminal's process group) ignore SIGINT, so that a
    Ctrl-C reaches the driver only, which cancels the points and closes the cluster in order; after
    it, a worker's own shutdown logging (below CRITICAL) is muted."""
    from distributed import WorkerPlugin

    class DriverOwnsCtrlC(WorkerPlugin):
        def setup(self, worker):
            import signal
            import threading

            if threading.current_thread() is threading.main_thread():
                signal.signal(signal.SIGINT, _quiet_after_ctrl_c)

    def _quiet_after_ctrl_c(signum, frame):
        """Ignore the Ctrl-C, and mute this worker's shutdown logging (:func:`_mute_worker_logging`)."""
        _mute_worker_logging()

    return DriverOwnsCtrlC()


def _mute_worker_logging() -> None:
    """On a worker: from now on keep its shutdown noise (a heartbeat to a scheduler the driver is
    closing, comms cut mid-message, with their tracebacks) off the user's terminal; the driver
    reports the outcome. Errors a user must see still come through at CRITICAL."""
    import logging

    for name in ("distributed", "tornado", "asyncio"):
        logger = logging.getLogger(name)
        logger.setLevel(logging.CRITICAL)
        for handler in logger.handlers:
            handler.setLevel(logging.CRITICAL)


def _mute_workers(client, timeout_s: float = 5.0) -> None:
    """Mute the local workers' shutdown logging before their cluster closes: a SIGTERM to the
    driver alone (a batch scheduler's) reaches no worker, so their SIGINT handler cannot do it.
    Waits at most ``timeout_s`` (a worker that does not answer is closed anyway)."""
    import threading

    def run():
        try:
            client.run(_mute_worker_logging, on_error="ignore")
        except Exception:  # the cluster is going away: nothing to mute
            pass

    t = threading.Thread(target=run, name="tongue-sweep-mute-workers", daemon=True)
    t.start()
    t.join(timeout_s)


def _capacity(client) -> int:
    """Points to keep in flight: one per worker thread the scheduler knows now (>= 1)."""
    try:
        return max(1, sum(client.nthreads().values()))
    except Exception:  # the scheduler is busy or gone: the next wait will say
        return 1


def map_points(client, fn, tasks: list, on_done, key_prefix: str = "tongue-sweep-point", poll_s: float = 1.0) -> None:
    """Run ``fn(task)`` for every task on the client's workers; call ``on_done(task, record)`` as
    each finishes, in completion order.

    At most one point per worker thread is in flight (counted again as workers come and go, e.g.
    with an adaptive dask-jobqueue cluster), so a worker holds only the point it runs and a worker
    that dies takes no other point with it. ``record`` is what ``fn`` returned, or for a point
    whose worker died or whose call raised, ``{"status": "crashed" | "error", "message": ...}``.
    A KeyboardInterrupt (Ctrl-C) cancels the points in flight and is re-raised.
    """
    import threading

    finished = threading.Event()  # set by the client's thread when any point in flight finishes
    pending = list(tasks)[::-1]
    running: dict = {}
    tag = f"{os.getpid()}-{id(tasks):x}"
    try:
        while pending or running:
            cap = _capacity(client)
            while pending and len(running) < cap:
                t = pending.pop()
                fut = client.submit(fn, t, key=f"{key_prefix}-{t.index}-{tag}", pure=False, retries=0)
                running[fut] = t
                fut.add_done_callback(lambda _f: finished.set())
            if not any(f.done() for f in running):
                finished.wait(timeout=poll_s)  # then count the workers again
            finished.clear()
            for fut in [f for f in running if f.done()]:
                task = running.pop(fut)
                try:
                    rec = fut.result()
                except Exception as exc:  # the call did not return: a dead worker, an unpicklable result
                    name = type(exc).__name__
                    if name == "KilledWorker":
                        rec = {"status": "crashed", "message": f"the worker running this point died ({name}: {exc})"}
                    else:
                        rec = {"status": "error", "message": f"{name}: {exc}"}
                fut.release()
                on_done(task, rec)
    except BaseException:
        try:
            client.cancel(list(running), force=True)
        except Exception:  # the cluster is closing anyway
            pass
        raise
