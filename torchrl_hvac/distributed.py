"""Scale-out: where the jobs of a sweep run, and the Ray runtime the DQN collectors use.

Two kinds of work leave the driver process (``docs/distributed.md``):

* **sweep cells** -- :func:`~torchrl_hvac.evaluation.sweep.run_cached` hands each cell to an
  engine: ``"local"`` (a spawn process pool on this machine, the default) or ``"ray"`` (one Ray
  task per cell, on a fresh local Ray instance or on the cluster at ``address``). The driver
  writes each record as it comes back, atomically, so a sweep that dies keeps what it finished
  and a rerun runs only the rest; a cell whose task fails or whose worker is killed is retried.
* **DQN collection** -- :func:`~torchrl_hvac.trainers.dqn.make_dqn_trainer` with
  ``collector="ray"`` builds TorchRL's own ``RayCollector`` inside :func:`ray_runtime`.

Files a job reads (checkpoints, collected data) are marked :class:`FileArg`: the local engine
passes the path, the Ray engine ships the bytes through Ray's object store and writes them into
a scratch folder on whichever machine runs the task, so a cluster needs no shared filesystem.

Ray is an optional extra: ``pip install 'torchrl-hvac[ray]'``.
"""

from __future__ import annotations

import contextlib
import os
import signal
import tempfile
from collections.abc import Callable, Iterator
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
from concurrent.futures.process import BrokenProcessPool
from dataclasses import dataclass
from multiprocessing import get_context
from pathlib import Path
from typing import Any

#: Where sweep jobs can run.
ENGINES = ("local", "ray")


class MissingExtraError(ImportError):
    """An optional dependency is not installed; the message says which extra brings it."""


class ClusterError(RuntimeError):
    """A Ray instance could not be started, or the cluster at the given address reached."""

    @classmethod
    def wrap(cls, options: dict, err: BaseException) -> ClusterError:
        """The error for ``ray.init(**options)`` failing with ``err``."""
        address = options.get("address")
        where = "a local Ray instance" if address in (None, "local") else f"{address!r}"
        return cls(f"could not start or reach {where}: {err}")


def require_ray():
    """The ``ray`` module, or a :class:`MissingExtraError` naming the extra to install."""
    try:
        import ray
    except ImportError as err:
        raise MissingExtraError(
            "running on Ray needs the 'ray' package, an optional extra of torchrl-hvac: "
            "pip install 'torchrl-hvac[ray]'"
        ) from err
    return ray


@contextlib.contextmanager
def ray_runtime(address: str | None = None, num_cpus: int | None = None) -> Iterator[Any]:
    """Ray, initialised for the ``with`` block.

    Args:
        address: a running cluster (``"auto"``, ``"HOST:6379"`` or ``"ray://HOST:10001"``);
            ``None`` or ``""`` uses ``$RAY_ADDRESS`` when set, else starts a fresh local
            instance bound to the loopback interface. Defaults to ``None``.
        num_cpus: CPUs of a fresh local instance; ``None`` takes every core. Ignored when
            connecting to a cluster. Defaults to ``None``.

    An instance started here is shut down when the block ends; a Ray runtime already
    initialised in this process is used as it is and left running.
    """
    ray = require_ray()
    if ray.is_initialized():
        yield ray
        return
    options = ray_init_options(address, num_cpus)
    try:
        ray.init(**options)
    except (ConnectionError, ValueError, RuntimeError) as err:
        raise ClusterError.wrap(options, err) from err
    try:
        yield ray
    finally:
        ray.shutdown()


def ray_init_options(address: str | None = None, num_cpus: int | None = None) -> dict:
    """The ``ray.init`` keywords of :func:`ray_runtime` (also given to TorchRL's
    ``RayCollector`` as its ``ray_init_config``)."""
    os.environ.setdefault("RAY_USAGE_STATS_ENABLED", "0")  # no phoning home
    address = address or os.environ.get("RAY_ADDRESS") or None
    options: dict[str, Any] = {"include_dashboard": False, "log_to_driver": False}
    if address is None:
        options.update(address="local", num_cpus=num_cpus, _node_ip_address="127.0.0.1")
    else:
        options["address"] = address
    return options


@dataclass(frozen=True)
class FileArg:
    """A file a job reads: passed as its path locally, as its bytes to a Ray task."""

    path: str


@dataclass(frozen=True)
class _Shipped:
    name: str
    ref: Any  # the Ray object holding the file's bytes


def _replace(obj, leaf: Callable[[Any], Any]):
    """``obj`` with ``leaf`` applied to every :class:`FileArg` or ``_Shipped`` inside
    tuples, lists and dict values."""
    if isinstance(obj, FileArg | _Shipped):
        return leaf(obj)
    if isinstance(obj, tuple | list):
        return type(obj)(_replace(item, leaf) for item in obj)
    if isinstance(obj, dict):
        return {key: _replace(value, leaf) for key, value in obj.items()}
    return obj


def _call_local(fn: Callable[..., dict], args: tuple) -> dict:
    return fn(*_replace(args, lambda f: f.path))


def _call_shipped(fn: Callable[..., dict], args: tuple) -> dict:
    import ray

    with tempfile.TemporaryDirectory(prefix="torchrl_hvac-task-") as scratch:
        landed: dict[str, str] = {}

        def land(shipped: _Shipped) -> str:
            if shipped.name not in landed:
                path = Path(scratch) / f"{len(landed)}-{shipped.name}"
                path.write_bytes(ray.get(shipped.ref))
                landed[shipped.name] = str(path)
            return landed[shipped.name]

        return fn(*_replace(args, land))


def _init_worker() -> None:
    """Pool workers leave Ctrl-C to the driver, which stops them (no traceback per worker),
    and make no progress-bar semaphore (a worker ended mid-job would leak it, and the resource
    tracker would warn about it at exit)."""
    import threading

    from tqdm import tqdm

    signal.signal(signal.SIGINT, signal.SIG_IGN)
    tqdm.set_lock(threading.RLock())


class LocalEngine:
    """Jobs on a spawn process pool of ``workers`` processes on this machine.

    A pool whose worker dies (killed, out of memory) breaks every job in flight; the engine
    reports each of them as failed and starts a fresh pool for whatever is submitted next.
    Workers ignore Ctrl-C: the driver catches it and :meth:`abort` ends them.
    """

    def __init__(self, workers: int = 1):
        self.workers = max(1, int(workers))
        self._pool: ProcessPoolExecutor | None = None

    def submit(self, fn: Callable[..., dict], args: tuple):
        if self._pool is None:
            self._pool = ProcessPoolExecutor(
                self.workers, mp_context=get_context("spawn"), initializer=_init_worker
            )
        return self._pool.submit(_call_local, fn, args)

    def wait(self, handles) -> list[tuple[Any, dict | None, BaseException | None]]:
        """The jobs among ``handles`` that ended (at least one): ``(handle, record, error)``."""
        done, _ = wait(handles, return_when=FIRST_COMPLETED)
        out = []
        for future in done:
            error = future.exception()
            if isinstance(error, BrokenProcessPool):
                error = RuntimeError("its worker process died (the pool was restarted)")
                self._drop_pool()
            out.append((future, None if error else future.result(), error))
        return out

    def _drop_pool(self) -> None:
        if self._pool is not None:
            self._pool.shutdown(wait=False, cancel_futures=True)
            self._pool = None

    def close(self) -> None:
        if self._pool is not None:
            self._pool.shutdown(wait=True, cancel_futures=True)
            self._pool = None

    def abort(self, handles=()) -> None:
        """Ends the workers now, jobs in flight included (after Ctrl-C)."""
        if self._pool is not None:
            processes = list(getattr(self._pool, "_processes", {}).values())
            for process in processes:
                process.terminate()
            self._pool.shutdown(wait=True, cancel_futures=True)
            self._pool = None


class RayEngine:
    """Each job a Ray task (one CPU) on a local instance or the cluster at ``address``.

    Tasks are submitted without Ray's own retries so that every failure comes back here to be
    reported and retried by the caller; a task whose worker process or node dies comes back as
    a ``ray.exceptions`` error like any other failure.
    """

    def __init__(self, workers: int | None = None, address: str | None = None):
        self._runtime = ray_runtime(address, workers)
        self.ray = self._runtime.__enter__()
        self._task = self.ray.remote(num_cpus=1, max_retries=0)(_call_shipped)
        self._files: dict[str, Any] = {}

    def _ship(self, file: FileArg) -> _Shipped:
        path = Path(file.path)
        key = str(path.resolve())
        if key not in self._files:
            try:
                self._files[key] = self.ray.put(path.read_bytes())
            except OSError as err:
                raise ValueError(f"cannot read {str(path)!r} to send to Ray: {err}") from err
        return _Shipped(path.name, self._files[key])

    def submit(self, fn: Callable[..., dict], args: tuple):
        return self._task.remote(fn, _replace(args, self._ship))

    def wait(self, handles) -> list[tuple[Any, dict | None, BaseException | None]]:
        ready, _ = self.ray.wait(list(handles), num_returns=1)
        out = []
        for ref in ready:
            try:
                out.append((ref, self.ray.get(ref), None))
            except self.ray.exceptions.RayError as err:
                out.append((ref, None, err))
        return out

    def close(self) -> None:
        self._files.clear()
        self._runtime.__exit__(None, None, None)

    def abort(self, handles=()) -> None:
        """Cancels the tasks in flight (after Ctrl-C), then closes."""
        for ref in handles:
            with contextlib.suppress(Exception):
                self.ray.cancel(ref, force=True)
        self.close()  # a local instance started here shuts down with its workers


def make_engine(engine: str, *, workers: int | None = None, address: str | None = None):
    """A :class:`LocalEngine` or :class:`RayEngine` for ``engine`` (one of :data:`ENGINES`)."""
    if engine not in ENGINES:
        raise ValueError(f"unknown engine {engine!r}; expected one of {ENGINES}")
    if engine == "ray":
        return RayEngine(workers, address)
    if address:
        raise ValueError(f"address {address!r} is for engine 'ray'; the local engine takes none")
    return LocalEngine(workers or os.cpu_count() or 1)


def short_error(error: BaseException) -> str:
    """The first line of ``error``'s message (a Ray error's message carries the whole remote
    traceback), prefixed with its type."""
    cause = getattr(error, "cause", None)
    shown = cause if isinstance(cause, BaseException) else error
    text = str(shown).strip().splitlines()
    return f"{type(shown).__name__}: {text[0] if text else ''}".rstrip(": ")
