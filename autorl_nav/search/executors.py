"""Where a generation's jobs run: this process, one process per core, or a Ray cluster. Every executor
answers submit(fn, job) with a concurrent.futures.Future; which trials share a population is decided by the
driver, never here, so the same seeds give the same trials on every executor."""

from __future__ import annotations

import concurrent.futures as cf
import importlib.util
import multiprocessing
import os
from typing import Callable

EXECUTORS = ("local", "ray")
NEEDS = {"ray": ("ray", "Ray", "autorl-nav[ray]")}  # executor: (module, what, pip install argument)


def check_executor(name: str) -> None:
    """ValueError naming the option if the executor is unknown or its package is not installed (checked without
    importing it: before a search creates anything)."""
    if name not in EXECUTORS:
        raise ValueError(f"--executor must be one of {EXECUTORS}, got {name!r}")
    if name in NEEDS and importlib.util.find_spec(NEEDS[name][0]) is None:
        module, what, extra = NEEDS[name]
        raise ValueError(f"--executor {name} needs {what}: pip install '{extra}'")


def _no_disk_cache() -> None:
    """In a worker process: compile in memory only (see train.loop.enable_compilation_cache)."""
    os.environ["AUTORL_NAV_XLA_CACHE"] = "0"


class LocalExecutor:
    """workers = 1: each job runs at once, in this process's main thread (XLA compiling in a helper thread of a
    process that had also loaded PyTorch aborted now and then, JAX 0.10.2); more: one spawned process per worker."""

    def __init__(self, workers: int = 1):
        if workers < 1:
            raise ValueError(f"--workers must be >= 1, got {workers}")
        self.workers = workers
        self.in_process = workers == 1
        self._pool = None if self.in_process else cf.ProcessPoolExecutor(
            max_workers=workers, mp_context=multiprocessing.get_context("spawn"), initializer=_no_disk_cache)

    def submit(self, fn: Callable, job) -> cf.Future:
        """Run fn(job): here and now with one worker (the Future comes back done), else when a worker is free."""
        if self._pool is not None:
            return self._pool.submit(fn, job)
        fut: cf.Future = cf.Future()
        try:
            fut.set_result(fn(job))
        except Exception as err:  # noqa: BLE001 - handed to the caller through the Future, as a pool would
            fut.set_exception(err)
        return fut

    def close(self, cancel: bool = False) -> None:
        """Wait for running jobs and release the workers; with cancel, stop the workers now (a resumed search
        trains their jobs again from the last checkpoints)."""
        if self._pool is None:
            return
        if cancel:  # ProcessPoolExecutor stops its workers itself only from Python 3.14 (terminate_workers)
            for proc in list((getattr(self._pool, "_processes", None) or {}).values()):
                proc.terminate()
        self._pool.shutdown(wait=True, cancel_futures=True)


class RayExecutor:
    """Jobs as Ray tasks (one CPU each by default) on the cluster at `address` ('local' starts one here)."""

    def __init__(self, address: str | None = None, cpus_per_job: float = 1.0):
        check_executor("ray")
        try:
            import ray
        except ImportError:  # found but broken
            raise ValueError("--executor ray needs Ray: pip install 'autorl-nav[ray]'") from None
        self._ray = ray
        if not ray.is_initialized():
            try:
                env = {"AUTORL_NAV_XLA_CACHE": "0", **({"AUTORL_NAV_CACHE": os.environ["AUTORL_NAV_CACHE"]}
                                                        if "AUTORL_NAV_CACHE" in os.environ else {})}
                ray.init(address=None if address in (None, "local") else address, include_dashboard=False,
                         log_to_driver=False, runtime_env={"env_vars": env})
            except (ConnectionError, RuntimeError, ValueError) as err:
                raise ValueError(f"--address {address!r}: cannot connect to a Ray cluster: {err}") from None
        self._cpus = cpus_per_job
        self._remote, self._refs = {}, []

    def submit(self, fn: Callable, job) -> cf.Future:
        """Run fn(job) as a Ray task; the Future resolves to its return value."""
        if fn not in self._remote:
            self._remote[fn] = self._ray.remote(num_cpus=self._cpus)(fn)
        self._refs.append(self._remote[fn].remote(job))
        return self._refs[-1].future()

    def close(self, cancel: bool = False) -> None:
        """Leave the cluster running; disconnect this driver (with cancel, after stopping its tasks)."""
        if cancel:
            for ref in self._refs:
                self._ray.cancel(ref, force=True)
        self._ray.shutdown()


def make_executor(name: str, workers: int = 1, address: str | None = None):
    """An executor by name; ValueError naming the option if unknown or not installed."""
    check_executor(name)
    return LocalExecutor(workers) if name == "local" else RayExecutor(address)
