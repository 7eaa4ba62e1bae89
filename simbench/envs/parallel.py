"""Run independent env jobs in parallel: `run_parallel(fn, tasks, workers)` → ``[fn(*t) for t in tasks]``, in task
order, in this process (workers = 1) or in a pool of spawned processes that exit when this one dies (the guard of
`simbench.generate.backends`: ``PR_SET_PDEATHSIG`` plus a parent watchdog). `fn` must be a module-level function."""

from __future__ import annotations

import os
from typing import Any, Callable, Sequence


def run_parallel(fn: Callable[..., Any], tasks: Sequence[tuple], workers: int,
                 progress: str | None = None) -> list[Any]:
    """``[fn(*t) for t in tasks]`` with `workers` processes; results in task order whatever the worker count.
    `progress`: the description of a tqdm bar on stderr counting finished tasks (None: no bar)."""
    from tqdm import tqdm

    bar = tqdm(total=len(tasks), desc=progress or "", unit="task", disable=progress is None, dynamic_ncols=True)
    try:
        if workers <= 1:
            out = []
            for t in tasks:
                out.append(fn(*t))
                bar.update()
            return out
        return _run_pool(fn, tasks, workers, bar)
    finally:
        bar.close()


def _run_pool(fn: Callable[..., Any], tasks: Sequence[tuple], workers: int, bar: Any) -> list[Any]:
    import multiprocessing
    from concurrent.futures import ProcessPoolExecutor, as_completed

    from simbench.generate.backends import _worker_init

    ctx = multiprocessing.get_context("spawn")
    futs: list = []
    with ProcessPoolExecutor(max_workers=workers, mp_context=ctx, initializer=_worker_init,
                             initargs=(os.getpid(),)) as ex:
        try:
            futs = [ex.submit(fn, *t) for t in tasks]
            for f in as_completed(futs):
                f.result()                       # the first failure stops the run
                bar.update()
            return [f.result() for f in futs]
        except BaseException:
            for f in futs:
                f.cancel()
            ex.shutdown(wait=True, cancel_futures=True)
            raise
