"""Run independent tasks in local processes or on a Ray cluster: the same function either way.

``run_tasks(fn, tasks, workers, ray_address)`` yields ``fn(*task)`` results as they finish
(order not kept). ``fn`` must be importable at module level (it is pickled by reference).
Ray is an optional extra (``pip install "ltima-gym[ray]"``); ``ray_address="local"`` starts a
local Ray instance, any other address joins that cluster.

A local worker exits by itself once the process that started it is gone (killed, even with
SIGKILL), and a run that stops early (an error, a consumer that stops reading) cancels the
tasks not yet started: no orphaned worker keeps the cores.
"""

from __future__ import annotations

import os
import threading
import time
from collections.abc import Callable, Iterator, Sequence
from concurrent.futures import ProcessPoolExecutor, as_completed
from multiprocessing import get_context
from typing import Any

__all__ = ["run_tasks"]

WATCH_SECONDS = 1.0  # how often a local worker checks that its parent is alive


def _exit_with_parent(parent: int) -> None:
    """Worker initializer: a daemon thread ends this process once its parent is gone."""

    def watch() -> None:
        while os.getppid() == parent:
            time.sleep(WATCH_SECONDS)
        os._exit(1)

    threading.Thread(target=watch, name="ltima-parent-watch", daemon=True).start()


def _ray(address: str):
    try:
        import ray
    except ImportError:
        raise ValueError('--ray needs Ray: pip install "ltima-gym[ray]" (or pip install ray)') from None
    if not ray.is_initialized():
        ray.init(address=None if address == "local" else address, include_dashboard=False,
                 log_to_driver=False, configure_logging=False)
    return ray


def run_tasks(fn: Callable[..., Any], tasks: Sequence[tuple], workers: int = 1,
              ray_address: str | None = None) -> Iterator[Any]:
    """Yield ``fn(*task)`` for every task: inline when ``workers <= 1`` (and no Ray), else in
    ``workers`` spawned processes, or as Ray tasks on ``ray_address``."""
    if not tasks:
        return
    if ray_address:
        ray = _ray(ray_address)
        remote = ray.remote(fn)
        pending = [remote.remote(*t) for t in tasks]
        while pending:
            ready, pending = ray.wait(pending, num_returns=1)
            yield ray.get(ready[0])
        return
    if workers <= 1 or len(tasks) == 1:
        for t in tasks:
            yield fn(*t)
        return
    pool = ProcessPoolExecutor(workers, mp_context=get_context("spawn"),
                               initializer=_exit_with_parent, initargs=(os.getpid(),))
    try:
        for fut in as_completed([pool.submit(fn, *t) for t in tasks]):
            yield fut.result()
    except BaseException:
        pool.shutdown(wait=False, cancel_futures=True)
        raise
    pool.shutdown()
