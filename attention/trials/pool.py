"""Trials in worker processes: the one pool pattern of the experiment harness.

:func:`run_tasks` calls a top-level function on each task, in this process (``jobs <= 1``)
or in a process pool (forked when the caller holds a single thread, else spawned: a fork
copies held locks), and hands each result to ``done`` as it finishes. The pool is shut
down and joined before it returns or raises, Ctrl-C included.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
from typing import Any

__all__ = ["run_tasks", "start_context"]


def start_context() -> Any:
    """``fork`` when this process runs a single thread (fast, and the caller's main
    module need not be importable), else ``spawn`` (forking a process that holds
    threads can copy a held lock)."""
    import multiprocessing
    import threading

    if threading.active_count() == 1 and "fork" in multiprocessing.get_all_start_methods():
        return multiprocessing.get_context("fork")
    return multiprocessing.get_context("spawn")


def run_tasks(fn: Callable[[Any], Any], tasks: Sequence[Any], jobs: int,
              done: Callable[[Any], None]) -> None:
    """``done(fn(task))`` for every task, in completion order."""
    if jobs <= 1 or len(tasks) <= 1:
        for task in tasks:
            done(fn(task))
        return
    pool = ProcessPoolExecutor(max_workers=min(jobs, len(tasks)), mp_context=start_context())
    try:
        pending = {pool.submit(fn, task) for task in tasks}
        while pending:
            finished, pending = wait(pending, return_when=FIRST_COMPLETED)
            for fut in finished:
                done(fut.result())
    finally:
        pool.shutdown(wait=True, cancel_futures=True)
