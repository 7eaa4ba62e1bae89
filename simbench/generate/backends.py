"""Execution backends for the job list: in-process, a spawn process pool, or Ray tasks.

Every backend runs the same function, `simbench.generate.pipeline.run_job`, on the same jobs; results arrive in
completion order (the files written do not depend on it). Workers set the GL backend (`simbench.gl`) before
anything imports MuJoCo; each worker keeps one renderer at a time. `gpu_ids` (from
`simbench.generate.devices.gpu_device_ids`) spreads the workers over the NVIDIA EGL devices, one device per
worker, round robin (pool workers in start order, Ray worker processes by pid); [] keeps the default device.
"""

from __future__ import annotations

import multiprocessing
import os
import time
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
from typing import Any, Iterator, Sequence

from simbench import gl
from simbench.generate.devices import assign_device
from simbench.generate.pipeline import run_job
from simbench.generate.plan import SequenceJob

#: seconds between two checks of a pool worker's parent (a worker outlives a killed parent by at most this)
PARENT_POLL_S = 0.5


def _exit_with_parent(parent_pid: int, poll_s: float = PARENT_POLL_S) -> None:
    """Make this (pool worker) process exit promptly once `parent_pid` is gone, however the parent died.

    After a ``kill -9`` of ``simbench generate`` nothing tells its pool workers: they sit idle (or finish their
    sequence) with parent pid 1, keep the multiprocessing resource tracker alive through the pipe they inherited,
    and a resumed run would share the output folder with them. Two guards: on Linux ``prctl(PR_SET_PDEATHSIG,
    SIGKILL)`` makes the kernel kill the worker when its parent goes (the worker is spawned from the thread that
    runs the pool, which lives as long as the parent's job loop); everywhere, a daemon thread polls
    ``os.getppid()`` every `poll_s` seconds and calls ``os._exit`` when the worker has been re-parented. A worker
    killed mid-sequence leaves only its ``.tmp-*`` folder, which the next run deletes. Once the workers are gone the
    resource tracker sees end-of-file on its pipe and exits too.
    """
    import signal
    import sys
    import threading

    if sys.platform.startswith("linux"):
        try:
            import ctypes
            libc = ctypes.CDLL(None, use_errno=True)
            PR_SET_PDEATHSIG = 1
            libc.prctl(PR_SET_PDEATHSIG, int(signal.SIGKILL), 0, 0, 0)
        except (OSError, AttributeError):  # pragma: no cover - no prctl: the polling thread still works
            pass
    if os.getppid() != parent_pid:  # the parent died before the guard was set up
        os._exit(1)

    def watch() -> None:
        while True:
            time.sleep(poll_s)
            if os.getppid() != parent_pid:
                os._exit(1)

    threading.Thread(target=watch, name="simbench-parent-watchdog", daemon=True).start()


def _worker_init(parent_pid: int | None = None, counter: Any = None, gpu_ids: Sequence[int] = ()) -> None:
    gl.configure()
    index = 0
    if counter is not None:  # this worker's start index: its device
        with counter.get_lock():
            index = int(counter.value)
            counter.value += 1
    assign_device(index, gpu_ids)
    if parent_pid is not None:
        _exit_with_parent(parent_pid)


def run_serial(jobs: Sequence[SequenceJob], out_root: str, source_factory: str | None,
               gpu_ids: Sequence[int] = ()) -> Iterator[dict[str, Any]]:
    """Run jobs one after the other in this process."""
    _worker_init(gpu_ids=gpu_ids)
    for job in jobs:
        yield run_job(job, out_root, source_factory)


def run_pool(jobs: Sequence[SequenceJob], out_root: str, source_factory: str | None,
             workers: int, gpu_ids: Sequence[int] = ()) -> Iterator[dict[str, Any]]:
    """Run jobs in a pool of `workers` spawned processes (at most `workers` jobs in flight)."""
    ctx = multiprocessing.get_context("spawn")
    pending = list(jobs)[::-1]
    counter = ctx.Value("i", 0)
    with ProcessPoolExecutor(max_workers=workers, mp_context=ctx, initializer=_worker_init,
                             initargs=(os.getpid(), counter, tuple(gpu_ids))) as ex:
        running: set = set()
        try:
            while pending or running:
                while pending and len(running) < workers:
                    running.add(ex.submit(run_job, pending.pop(), out_root, source_factory))
                done, running = wait(running, return_when=FIRST_COMPLETED)
                for fut in done:
                    yield fut.result()
        except BaseException:
            for fut in running:
                fut.cancel()
            ex.shutdown(wait=True, cancel_futures=True)
            raise


def _ray_job(job: SequenceJob, out_root: str, source_factory: str | None, gpu_ids: Sequence[int]) -> dict[str, Any]:
    """`run_job` in a Ray worker process, on the device of that process (by pid, set once per process)."""
    assign_device(os.getpid(), gpu_ids)
    return run_job(job, out_root, source_factory)


def run_ray(jobs: Sequence[SequenceJob], out_root: str, source_factory: str | None, address: str | None,
            workers: int | None = None, gpu_ids: Sequence[int] = ()) -> Iterator[dict[str, Any]]:
    """Run jobs as Ray tasks (1 CPU each) on the cluster at `address`, or on a local instance when `address` is
    None/"" (``num_cpus=workers``). `out_root` must be visible at the same path on every node (shared storage)."""
    import ray

    started = False
    if not ray.is_initialized():
        kwargs: dict[str, Any] = {"include_dashboard": False, "log_to_driver": True,
                                  "runtime_env": {"env_vars": gl.configure()}}
        if address:
            ray.init(address=address, **kwargs)
        else:
            ray.init(num_cpus=max(1, int(workers or 1)), **kwargs)
        started = True
    try:
        task = ray.remote(num_cpus=1, max_retries=2)(_ray_job)
        refs = [task.remote(job, out_root, source_factory, tuple(gpu_ids)) for job in jobs]
        try:
            while refs:
                done, refs = ray.wait(refs, num_returns=1)
                for ref in done:
                    yield ray.get(ref)
        except BaseException:
            for ref in refs:
                ray.cancel(ref, force=True)
            raise
    finally:
        if started:
            ray.shutdown()
