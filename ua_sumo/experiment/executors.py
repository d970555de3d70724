"""Executors: they only map episode indices to results (``EpisodeFiles`` or ``EpisodeFailure``).

``SerialExecutor`` runs episodes in this process; ``PoolExecutor`` in local worker processes
(libsumo holds one simulation per process), where a worker that dies costs only its own episode
and is replaced, and workers are recycled after ``worker_max_episodes``; ``RayExecutor`` in Ray
actors, one episode at a time each, on a local instance or a cluster. Every executor runs the
same pure ``episode_files(config, index)``, so the files are the same bytes whichever runs them.
Results come back as they finish; closing the iterator (Ctrl-C, SIGTERM) stops every worker.

Start-up is what keeps two workers from being twice one on short runs: a fresh interpreter
spends seconds importing pandas, numba and libsumo and loading the kernels before its first
episode. Where the platform can, the pool therefore forks its workers from the main process
after ``prepare`` (the kernels and the car model are then already in memory, and a worker is
ready in milliseconds); Ray's actors are created, and import and warm up, as soon as the
executor exists, so that this overlaps the main process's own preparation.
"""

from __future__ import annotations

import multiprocessing
import os
import signal
import sys
from collections import deque
from collections.abc import Iterator, Sequence
from dataclasses import dataclass
from multiprocessing.connection import wait
from typing import Protocol

from ua_sumo.experiment.config import ExperimentConfig
from ua_sumo.experiment.worker import EpisodeFailure, EpisodeFiles, episode_files

Result = EpisodeFiles | EpisodeFailure


class Executor(Protocol):
    name: str
    workers: int

    def run(self, config: ExperimentConfig, indices: Sequence[int]) -> Iterator[Result]: ...

    def close(self) -> None: ...


def kernel_groups(config: ExperimentConfig) -> tuple[str, ...]:
    """The groups of ``ua_sumo.kernels.WARMERS`` that the episodes of ``config`` call: all
    but the model-based detector's core unless a model-based or fused detector runs (a data
    set of car following runs no detector)."""
    from ua_sumo.kernels import WARMERS

    kinds = config.detector.kinds if config.experiment.kind != "car_following" else ()
    model_based = any(k in ("model_based", "fused") for k in kinds)
    return tuple(g for g in WARMERS if model_based or g != "model_based")


def warm_kernels(groups: Sequence[str] | None = None, workers: int = 1) -> None:
    """Compile or load the numba kernels before the first episode, so that no episode pays
    for a compile (``ua_sumo.kernels``; ``groups`` default all). ``workers`` > 1 compiles on
    that many processes at once where a fork is safe."""
    from ua_sumo.kernels import warm_all

    warm_all(groups, workers if fork_is_safe() else 1)


def prepare(config: ExperimentConfig, workers: int = 1) -> None:
    """What every episode of ``config`` needs and the first would otherwise pay for: the
    kernels its episodes call (``kernel_groups``; on ``workers`` processes, see
    ``warm_kernels``), the car model of the plant its drivers drive (measured once, then kept
    on disk for the workers, ``ua_sumo.drivers.car_model``), the modules and weights of its
    detectors (one throwaway set is built; seconds on first use), and for SUMO episodes
    libsumo and the egos' steady starts (``sim.episode.prepare_starts``). Forked pool workers
    inherit all of it; a spawned one prepares for the first config it is given."""
    from ua_sumo.drivers.car_model import car_model

    warm_kernels(kernel_groups(config), workers)
    kind = config.experiment.kind
    car_model(config.car_following.plant if kind == "car_following" else config.episode.plant)
    if kind != "car_following" and config.detector.kinds:
        from ua_sumo.detect.config import build_detectors

        build_detectors(config.detector)
    if kind == "sumo":
        from ua_sumo.sim.episode import prepare_starts

        prepare_starts(config.episode, config.experiment.roads or (config.episode.road,))


def available_cores() -> int:
    if hasattr(os, "sched_getaffinity"):
        return len(os.sched_getaffinity(0))
    return os.cpu_count() or 1


class SerialExecutor:
    """Episodes one after the other in this process."""

    name = "serial"
    workers = 1

    def run(self, config: ExperimentConfig, indices: Sequence[int]) -> Iterator[Result]:
        for index in indices:
            yield episode_files(config, index)

    def close(self) -> None:
        pass


# ---------------------------------------------------------------------- local process pool


def _die_with_parent() -> None:
    """Ask Linux to kill this worker when its parent dies (no orphans after a kill -9)."""
    try:
        import ctypes

        libc = ctypes.CDLL("libc.so.6", use_errno=True)
        libc.prctl(1, signal.SIGKILL)  # PR_SET_PDEATHSIG
    except (OSError, AttributeError):  # not Linux: the closed pipe ends the worker instead
        pass


def fork_is_safe() -> bool:
    """Whether this process may fork its pool workers: the platform has ``fork`` and no SUMO
    simulation is open here (libsumo's one simulation per process would come along)."""
    if "fork" not in multiprocessing.get_all_start_methods():
        return False
    world = sys.modules.get("ua_sumo.sim.sumo_world")
    return getattr(world, "_active_world", None) is None


def _after_fork(others: Sequence[object]) -> None:
    """In a forked worker: drop the parent's ends of the pipes (its own and the other
    workers'; else a worker sees no end of file when the parent dies), and open fresh console
    streams (a thread of the parent, such as the progress bar's monitor, may have held their
    locks at the fork)."""
    for conn in others:
        conn.close()
    sys.stdout = open(1, "w", closefd=False)  # noqa: SIM115 (the process's own stream)
    sys.stderr = open(2, "w", closefd=False, buffering=1)  # noqa: SIM115


def _pool_worker(conn, forked_from: Sequence[object] | None = None) -> None:
    """A worker process: episodes in, results out, until told to stop or the pipe closes.
    ``forked_from``: in a forked worker, the parent's ends of the pipes."""
    _die_with_parent()
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # the parent decides when to stop
    signal.signal(signal.SIGTERM, signal.SIG_DFL)
    if forked_from is not None:
        _after_fork(forked_from)
    # Forked after prepare: nothing left to do; spawned: prepares (mostly loads from disk)
    # for each config it is given that differs from the last.
    last = None
    while True:
        try:
            message = conn.recv()
        except (EOFError, OSError):
            return
        if message is None:
            return
        config, index = message
        if forked_from is None and config != last:
            prepare(config)
            last = config
        conn.send(episode_files(config, index))


@dataclass(slots=True)
class _Worker:
    process: multiprocessing.process.BaseProcess
    conn: object
    index: int | None = None
    done: int = 0


def death_cause(exitcode: int | None) -> str:
    """A worker's exit code in words."""
    if exitcode is None:
        return "worker process vanished"
    if exitcode < 0:
        try:
            name = signal.Signals(-exitcode).name
        except ValueError:
            name = f"signal {-exitcode}"
        return f"worker process was killed by {name}"
    return f"worker process exited with code {exitcode}"


class PoolExecutor:
    """Local worker processes, each with its own libsumo. ``start_method``: ``fork`` (a copy
    of this process, with the kernels and car model it has loaded: ready at once), ``spawn``
    (a clean interpreter that imports and loads them itself, seconds), or None for ``fork``
    where :func:`fork_is_safe` says so and ``spawn`` otherwise. Forked workers are started
    when ``run`` is called, so call it after ``prepare``."""

    name = "pool"

    def __init__(
        self, workers: int, max_episodes: int = 50, start_method: str | None = None
    ) -> None:
        if workers < 1:
            raise ValueError("a pool needs at least one worker")
        if max_episodes < 1:
            raise ValueError("a pool worker must run at least one episode (max_episodes >= 1)")
        if start_method not in (None, "fork", "spawn"):
            raise ValueError(f"start_method must be 'fork', 'spawn' or None, got {start_method!r}")
        self.workers = workers
        self.max_episodes = max_episodes
        self.start_method = start_method
        self._pool: list[_Worker] = []
        self.started = 0
        """Worker processes started so far (replacements and recycling included)."""

    def _method(self) -> str:
        if self.start_method == "fork" and not fork_is_safe():
            raise RuntimeError(
                "cannot fork pool workers here: no fork on this platform, or a SUMO simulation "
                "is open in this process; use start_method='spawn'"
            )
        return self.start_method or ("fork" if fork_is_safe() else "spawn")

    def _start(self) -> _Worker:
        method = self._method()
        ctx = multiprocessing.get_context(method)
        parent, child = ctx.Pipe()
        # A forked child also holds the parent's end of its own pipe and of the others'.
        others = [parent, *(w.conn for w in self._pool)] if method == "fork" else None
        process = ctx.Process(target=_pool_worker, args=(child, others), daemon=True)
        process.start()
        child.close()
        self.started += 1
        worker = _Worker(process, parent)
        self._pool.append(worker)
        return worker

    def _retire(self, worker: _Worker, kill: bool = False) -> None:
        self._pool.remove(worker)
        try:
            if kill:
                worker.process.terminate()
            else:
                worker.conn.send(None)
        except (OSError, ValueError):
            pass
        worker.process.join(timeout=5.0)
        if worker.process.is_alive():
            worker.process.kill()
            worker.process.join(timeout=5.0)
        worker.conn.close()

    def run(self, config: ExperimentConfig, indices: Sequence[int]) -> Iterator[Result]:
        todo = deque(indices)
        try:
            while todo or any(w.index is not None for w in self._pool):
                while todo and len(self._pool) < min(self.workers, len(todo) + self._busy()):
                    self._start()
                for w in self._pool:
                    if w.index is None and todo:
                        w.index = todo.popleft()
                        w.conn.send((config, w.index))
                busy = [w for w in self._pool if w.index is not None]
                ready = set(wait([w.conn for w in busy] + [w.process.sentinel for w in busy]))
                for w in busy:
                    if w.conn in ready or w.process.sentinel in ready:
                        yield from self._collect(w)
        finally:
            for w in list(self._pool):
                self._retire(w, kill=w.index is not None)

    def _busy(self) -> int:
        return sum(w.index is not None for w in self._pool)

    def _collect(self, w: _Worker) -> Iterator[Result]:
        index = w.index
        try:
            result = w.conn.recv() if w.conn.poll() else None
        except (EOFError, OSError):
            result = None
        if result is None:  # it died on this episode
            w.process.join(timeout=5.0)
            cause = death_cause(w.process.exitcode)
            w.index = None
            self._retire(w, kill=True)
            yield EpisodeFailure(index, f"{cause} while running episode {index}\n", cause)
            return
        w.index = None
        w.done += 1
        if w.done >= self.max_episodes:
            self._retire(w)
        yield result

    def close(self) -> None:
        for w in list(self._pool):
            self._retire(w, kill=w.index is not None)


# ---------------------------------------------------------------------- Ray


class _EpisodeActor:
    """A Ray actor that owns its process: one SUMO at a time, episodes one after another.
    Created with the run's config it prepares what that config's episodes need (``prepare``),
    so the first episode pays for neither the kernels nor the car model."""

    def __init__(self, config: ExperimentConfig | None = None) -> None:
        if config is None:
            warm_kernels()
        else:
            prepare(config)

    def run(self, config: ExperimentConfig, index: int) -> Result:
        return episode_files(config, index)


class RayExecutor:
    """Episodes in Ray actors. ``address``: ``local`` starts a local instance (bound to the
    loopback, no dashboard), ``auto`` joins the running cluster or else starts a local one, any
    other value is a cluster address. On a cluster every node needs ua-sumo installed (its wheel
    carries the networks as package data).

    The actors are created here, ``min(workers, episodes)`` of them, and start importing and
    preparing for ``config`` at once, while this process goes on with its own preparation; a
    run that needs more creates the rest."""

    name = "ray"

    def __init__(
        self,
        address: str = "auto",
        workers: int = 0,
        config: ExperimentConfig | None = None,
        episodes: int | None = None,
    ) -> None:
        import ray

        self._ray = ray
        self._owns = False
        if not ray.is_initialized():
            local = dict(
                include_dashboard=False,
                num_cpus=workers or available_cores(),
                _node_ip_address="127.0.0.1",
                log_to_driver=False,
                configure_logging=False,
            )
            if address == "local":
                ray.init(**local)
            elif address == "auto":
                try:
                    ray.init(address="auto", log_to_driver=False, configure_logging=False)
                except ConnectionError:
                    ray.init(**local)
            else:
                ray.init(address=address, log_to_driver=False, configure_logging=False)
            self._owns = True
        cpus = int(ray.cluster_resources().get("CPU", 1))
        self.workers = min(workers, cpus) if workers else cpus
        self._actor_cls = ray.remote(num_cpus=1, max_restarts=0)(_EpisodeActor)
        self._config = config
        first = self.workers if episodes is None else min(self.workers, max(0, episodes))
        self._actors: list = [self._actor_cls.remote(config) for _ in range(first)]

    def run(self, config: ExperimentConfig, indices: Sequence[int]) -> Iterator[Result]:
        ray = self._ray
        todo = deque(indices)
        running: dict = {}
        while len(self._actors) < min(self.workers, len(todo)):
            self._actors.append(self._actor_cls.remote(self._config or config))
        idle = list(self._actors)
        try:
            while todo or running:
                while idle and todo:
                    actor, index = idle.pop(), todo.popleft()
                    running[actor.run.remote(config, index)] = (actor, index)
                done, _ = ray.wait(list(running), num_returns=1)
                for ref in done:
                    actor, index = running.pop(ref)
                    try:
                        result = ray.get(ref)
                    except ray.exceptions.RayError as e:
                        cause = f"Ray actor failed: {type(e).__name__}"
                        result = EpisodeFailure(index, f"{cause} on episode {index}:\n{e}\n", cause)
                        ray.kill(actor)
                        self._actors.remove(actor)
                        actor = self._actor_cls.remote(self._config or config)
                        self._actors.append(actor)
                    idle.append(actor)
                    yield result
        finally:
            # Killing the actors ends their episodes (Ray refuses a forced cancel of an actor's
            # task, which this did before).
            self.close()

    def close(self) -> None:
        for actor in self._actors:
            self._ray.kill(actor)
        self._actors = []
        if self._owns and self._ray.is_initialized():
            self._ray.shutdown()
            self._owns = False


def make_executor(config: ExperimentConfig, n_episodes: int) -> Executor:
    """The executor the config asks for (``experiment.executor``, ``workers``)."""
    run = config.experiment
    workers = max(1, min(run.workers or available_cores(), max(1, n_episodes)))
    kind = run.executor
    if kind == "auto":
        kind = "serial" if workers == 1 else "pool"
    if kind == "serial":
        return SerialExecutor()
    if kind == "pool":
        return PoolExecutor(workers, run.worker_max_episodes)
    return RayExecutor(run.ray_address, run.workers, config=config, episodes=n_episodes)
