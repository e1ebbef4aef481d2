"""Independent tasks on Dask: a LocalCluster on this machine or an existing cluster.

Dask is an optional dependency (``pip install "laksa-ocp[distributed]"``).
:func:`map_chunks` sends one payload (e.g. a model's CasADi Functions, which pickle
through their serialisation) to every worker once, then runs chunks of items as tasks
that use the worker's copy: nothing is rebuilt or sent again per task.
"""

from __future__ import annotations

import importlib
import logging
import pickle
import time
from collections.abc import Callable, Sequence
from typing import Any

from .checks import ArgumentError
from .exceptions import LaksaError

INSTALL_HINT = 'parallel runs need Dask: pip install "laksa-ocp[distributed]"'


def dask_available() -> bool:
    """Whether ``distributed`` can be imported."""
    try:
        import distributed  # noqa: F401
    except ImportError:
        return False
    return True


def open_client(workers: int | None = None, scheduler: str | None = None):
    """A Dask client and the cluster it started (``None`` for an existing one).

    Parameters
    ----------
    workers
        Start a ``distributed.LocalCluster`` of this many worker processes, one thread
        each (CasADi's integrators hold the interpreter, so threads would not help).
    scheduler
        Address of an existing scheduler (e.g. ``tcp://10.0.0.5:8786``).
    """
    if (workers is None) == (scheduler is None):
        raise ArgumentError("--workers/--scheduler", "give exactly one of them")
    if workers is not None and (isinstance(workers, bool) or not isinstance(workers, int) or workers < 1):
        raise ArgumentError("--workers", f"expected an integer >= 1, got {workers!r}")
    try:
        from distributed import Client, LocalCluster
    except ImportError:
        raise LaksaError(INSTALL_HINT) from None
    if scheduler is not None:
        try:
            return Client(scheduler, timeout="20s"), None
        except OSError as exc:
            raise LaksaError(f"--scheduler {scheduler}: cannot connect ({exc})") from None
    cluster = LocalCluster(
        n_workers=workers,
        threads_per_worker=1,
        processes=True,
        # the scheduler's HTTP server on a free port: with None it still takes 8787 and
        # warns (moving to another port) when a second cluster runs on this machine
        dashboard_address=":0",
        silence_logs=logging.ERROR,
    )
    return Client(cluster), cluster


def chunks(items: Sequence[Any], workers: int, chunk: int | None = None) -> list[list[Any]]:
    """``items`` cut into consecutive chunks: ``chunk`` each, or by default about four
    per worker (at most 8 items), so the load evens out and progress is seen often."""
    if chunk is None:
        chunk = max(1, min(8, -(-len(items) // (4 * max(workers, 1)))))
    if chunk < 1:
        raise ArgumentError("chunk", f"expected an integer >= 1, got {chunk}")
    return [list(items[i : i + chunk]) for i in range(0, len(items), chunk)]


def map_chunks(
    fn: Callable[..., list[Any]],
    payload: Any,
    items: Sequence[Any],
    *args: Any,
    workers: int | None = None,
    scheduler: str | None = None,
    chunk: int | None = None,
    on_result: Callable[[list[Any]], None] | None = None,
) -> tuple[list[list[Any]], int, dict[str, float]]:
    """``fn(payload, *args, chunk_of_items)`` for chunks of ``items`` on Dask.

    The payload is pickled once and scattered to every worker (``broadcast``); each
    task gets the worker's copy.

    Returns
    -------
    tuple
        The results of the chunks in item order, the number of workers, and timings:
        the payload's pickled size (``pickle_bytes``) and unpickling time
        (``unpickle_s``, measured here), the time to start or reach the cluster and
        import ``fn``'s module on every worker (``cluster_start_s``), and to run the
        tasks (``tasks_s``, sending the payload included).
    """
    blob = pickle.dumps(payload, protocol=pickle.HIGHEST_PROTOCOL)
    t0 = time.perf_counter()
    pickle.loads(blob)
    info = {"pickle_bytes": float(len(blob)), "unpickle_s": time.perf_counter() - t0}
    t0 = time.perf_counter()
    client, cluster = open_client(workers, scheduler)
    try:
        from distributed import as_completed

        n_workers = len(client.scheduler_info()["workers"])
        if n_workers == 0:
            client.wait_for_workers(1, timeout=60)
            n_workers = len(client.scheduler_info()["workers"])
        # the task's module imported on every worker before the clock of the tasks
        # starts (part of a cluster's start, paid once per worker)
        client.run(importlib.import_module, fn.__module__)
        t1 = time.perf_counter()
        info["cluster_start_s"] = t1 - t0
        shared = client.scatter(payload, broadcast=True, hash=False)
        parts = chunks(items, n_workers, chunk)
        futures = [client.submit(fn, shared, *args, part, pure=False) for part in parts]
        index = {f.key: k for k, f in enumerate(futures)}
        results: list[list[Any] | None] = [None] * len(parts)
        for fut in as_completed(futures):
            res = fut.result()
            results[index[fut.key]] = res
            if on_result is not None:
                on_result(res)
        info["tasks_s"] = time.perf_counter() - t1
        return [r for r in results if r is not None], n_workers, info
    finally:
        client.close()
        if cluster is not None:
            cluster.close()
