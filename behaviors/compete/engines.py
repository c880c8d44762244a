"""Where episodes run: a local process pool (the default) or a Ray cluster.

Both take the same `Episode`s and return the same result dicts (`episode.run_episode`), so a
batch gives the same results per (world, seed, overrides) on either. The batch loop keeps at
most `capacity` episodes in flight and asks `wait` for the ones that finished:

    engine.start()
    handle = engine.submit(episode)
    for handle, result in engine.wait(handles, timeout): ...   # result may be WORKER_DIED
    engine.close()

`LocalPool`: `capacity` spawned processes (default: every core), each single-threaded
(`episode.WORKER_ENV`, `cv2.setNumThreads(0)`) with the same string-hash seed, ignoring Ctrl-C
(the parent stops them) and killed with the parent. A worker that dies (a segfault, the OOM
killer) breaks the pool: its in-flight episodes come back as `WORKER_DIED` and the pool is
started again.

`RayEngine`: `ray.init(address=...)` (`auto`: the cluster this machine belongs to; an address
such as `127.0.0.1:6379`; `local`: a Ray instance of this process's own, with `capacity` CPUs);
one task per episode with `num_cpus=1` and the same one-thread environment. Every node needs
botlab installed (`pip install 'botlab-robotics[cluster]'`) and the mission file at the same path.
"""

from __future__ import annotations

import concurrent.futures as cf
import logging
import multiprocessing
import os
from typing import Any
from concurrent.futures.process import BrokenProcessPool

from ..errors import BotlabError
from .episode import WORKER_ENV, Episode, init_worker, run_episode

#: A result placeholder: the process running the episode died before it could answer.
WORKER_DIED = object()


class EngineError(BotlabError):
    """An engine that cannot start (Ray missing, no cluster at the address); exit status 2."""


def default_workers() -> int:
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:
        return max(1, os.cpu_count() or 1)


class LocalPool:
    """A pool of `workers` spawned, single-threaded processes on this machine."""

    name = "local"

    def __init__(self, workers: int | None = None):
        self.capacity = workers or default_workers()
        self._executor: cf.ProcessPoolExecutor | None = None
        self._saved_env: dict = {}

    def start(self) -> None:
        # Spawned children inherit the environment: one thread each from their first import, one hash seed.
        for key, value in WORKER_ENV.items():
            self._saved_env.setdefault(key, os.environ.get(key))
            os.environ[key] = value
        self._executor = cf.ProcessPoolExecutor(max_workers=self.capacity, mp_context=multiprocessing.get_context("spawn"),
                                                initializer=init_worker)

    def submit(self, episode: Episode):
        try:
            return self._executor.submit(run_episode, episode)  # type: ignore[union-attr]  # started
        except BrokenProcessPool:
            self._restart()
            return self._executor.submit(run_episode, episode)  # type: ignore[union-attr]  # started

    def wait(self, handles: list, timeout: float) -> list:
        if not handles:
            return []
        done, _ = cf.wait(handles, timeout=timeout, return_when=cf.FIRST_COMPLETED)
        out, broken = [], False
        for future in done:
            try:
                out.append((future, future.result()))
            except BrokenProcessPool:
                broken = True
                out.append((future, WORKER_DIED))
        if broken:
            self._restart()
        return out

    def _restart(self) -> None:
        self._executor.shutdown(wait=False, cancel_futures=True)  # type: ignore[union-attr]  # started
        self._executor = cf.ProcessPoolExecutor(max_workers=self.capacity, mp_context=multiprocessing.get_context("spawn"),
                                                initializer=init_worker)

    def close(self, cancel: bool = False) -> None:
        if self._executor is not None:
            if cancel:
                # Ctrl-C: running episodes are abandoned (they are not in the table, so a re-run does them).
                processes = list((getattr(self._executor, "_processes", None) or {}).values())
                self._executor.shutdown(wait=False, cancel_futures=True)
                for p in processes:
                    if p.is_alive():
                        p.terminate()
                for p in processes:
                    p.join(timeout=5)
            else:
                self._executor.shutdown(wait=True)
            self._executor = None
        for key, value in self._saved_env.items():
            if value is None:
                os.environ.pop(key, None)
            else:
                os.environ[key] = value
        self._saved_env = {}

    def describe(self) -> dict:
        return {"engine": "local", "workers": self.capacity}


class RayEngine:
    """Episodes as Ray tasks (see the module docstring)."""

    name = "ray"

    def __init__(self, address: str, workers: int | None = None):
        self.address = address
        self.requested = workers
        self.capacity = workers or 1
        self._ray: Any = None                 # the ray module, once started
        self._remote: Any = None
        self._owns = False

    def start(self) -> None:
        try:
            import ray
        except ImportError:
            raise EngineError("--cluster needs Ray, which is not installed: pip install 'botlab-robotics[cluster]'") from None
        self._ray = ray
        runtime_env = {"env_vars": dict(WORKER_ENV)}
        try:
            if ray.is_initialized():
                pass
            elif self.address == "local":
                ray.init(num_cpus=self.requested or default_workers(), include_dashboard=False,
                         log_to_driver=False, logging_level=logging.ERROR, runtime_env=runtime_env)
                self._owns = True
            else:
                ray.init(address=self.address, log_to_driver=False, logging_level=logging.ERROR, runtime_env=runtime_env)
                self._owns = True
        except (ConnectionError, RuntimeError, ValueError) as e:
            raise EngineError(f"--cluster {self.address}: {_ray_problem(e)}") from None
        if self.requested is None:
            self.capacity = max(1, int(ray.cluster_resources().get("CPU", 1)))
        self._remote = ray.remote(num_cpus=1, max_retries=1)(run_episode)

    def submit(self, episode: Episode):
        return self._remote.remote(episode)

    def wait(self, handles: list, timeout: float) -> list:
        if not handles:
            return []
        ready, _ = self._ray.wait(handles, num_returns=1, timeout=timeout)
        if ready:                              # take whatever else is ready too, without waiting
            more, _ = self._ray.wait([h for h in handles if h not in ready], num_returns=len(handles) - len(ready),
                                     timeout=0) if len(handles) > len(ready) else ([], [])
            ready = list(ready) + list(more)
        out = []
        for ref in ready:
            try:
                out.append((ref, self._ray.get(ref)))
            except self._ray.exceptions.RayError:
                out.append((ref, WORKER_DIED))
        return out

    def close(self, cancel: bool = False) -> None:
        if self._ray is None:
            return
        if self._owns:
            self._ray.shutdown()
        self._ray = None

    def describe(self) -> dict:
        return {"engine": "ray", "address": self.address, "workers": self.capacity}


def _ray_problem(e: Exception) -> str:
    """Ray's reason, in botlab's terms: Ray's own advice names a `--address` flag of *its*
    command line (`ray start`), which `botlab compete` does not have."""
    if "--address" not in str(e):
        return f"cannot connect to Ray: {e}"
    return ("no running Ray cluster found (auto joins the one `ray start --head` started on this machine, or "
            "the one RAY_ADDRESS names); give its address as --cluster HOST:PORT, or use --cluster local for a "
            "Ray instance of this command's own")


def make_engine(workers: int | None, cluster: str | None):
    return RayEngine(cluster, workers) if cluster else LocalPool(workers)
