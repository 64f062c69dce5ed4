"""Many independent jobs on Ray: a small local Ray by default, an existing cluster by address.

The local Ray is kept small and private: ``num_cpus`` workers (2 by default), no dashboard, no
usage statistics, bound to 127.0.0.1. :func:`ray_map` runs ``fn`` on each item with at most
``ahead`` tasks in flight and yields the outcomes in the items' order, so a large set never
sits in memory at once. A task that fails is an :class:`Outcome` with its error (the caller
decides whether that is a row or an error), never a crash of the whole run.
"""

from __future__ import annotations

import logging
import os
import sys
from collections import deque
from collections.abc import Callable, Iterable, Iterator
from dataclasses import dataclass
from types import ModuleType
from typing import Any, Generic, TypeVar

from monitor.report import require

log = logging.getLogger(__name__)

T = TypeVar("T")
R = TypeVar("R")
LOCAL_CPUS = 2
LOCAL_OBJECT_STORE_BYTES = 256 * 1024 * 1024


@dataclass(frozen=True)
class Outcome(Generic[R]):
    value: R | None
    error: str = ""  # "": the task returned value
    exc: BaseException | None = None

    @property
    def ok(self) -> bool:
        return not self.error

    def get(self) -> R:
        """The value, or the task's own exception raised again."""
        if self.exc is not None:
            raise self.exc
        return self.value  # type: ignore[return-value]


def start_ray(address: str | None = None, num_cpus: int = LOCAL_CPUS) -> ModuleType:
    """``ray`` initialised: connected to ``address`` (``ray://HOST:PORT`` or ``auto``) or a
    local Ray of ``num_cpus`` workers on the loopback; an initialised Ray is reused."""
    os.environ.setdefault("RAY_USAGE_STATS_ENABLED", "0")  # never phone home
    if not address:  # a local Ray: its node address is the loopback, so its servers bind there
        os.environ.setdefault("RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER", "0")  # read at import
    os.environ.setdefault("RAY_DISABLE_IMPORT_WARNING", "1")
    imported = "ray" in sys.modules
    ray = require("ray", "running on Ray")
    if not address and imported:  # imported before these settings: the same for this process
        ray._private.ray_constants.ENABLE_RAY_CLUSTER = False
    if ray.is_initialized():
        return ray
    if address:
        log.info("connecting to the Ray cluster at %s", address)
        ray.init(address=address, log_to_driver=False)
    else:
        ray.init(
            num_cpus=num_cpus,
            include_dashboard=False,
            _node_ip_address="127.0.0.1",
            object_store_memory=LOCAL_OBJECT_STORE_BYTES,
            log_to_driver=False,
            configure_logging=False,
        )
    return ray


def available() -> bool:
    """Whether Ray is installed (without importing it: its settings are read at import)."""
    import importlib.util

    return importlib.util.find_spec("ray") is not None


def _describe(exc: BaseException) -> str:
    cause = getattr(exc, "cause", None)
    inner = cause if isinstance(cause, BaseException) else exc
    text = str(inner).strip().splitlines()
    return f"{type(inner).__name__}: {text[-1] if text else ''}"


def ray_map(
    fn: Callable[[T], R],
    items: Iterable[T],
    *,
    address: str | None = None,
    num_cpus: int = LOCAL_CPUS,
    ahead: int | None = None,
    num_cpus_per_task: float = 1.0,
) -> Iterator[Outcome[R]]:
    """``fn(item)`` for each item on Ray, outcomes in item order (``fn`` must be importable by
    the workers: a module-level function of an installed package)."""
    ray = start_ray(address, num_cpus)
    remote = ray.remote(num_cpus=num_cpus_per_task, max_retries=0)(fn)
    cap = ahead if ahead is not None else max(2, 2 * int(ray.cluster_resources().get("CPU", 2)))
    pending: deque[Any] = deque()
    it = iter(items)
    done = False
    while pending or not done:
        while not done and len(pending) < cap:
            try:
                pending.append(remote.remote(next(it)))
            except StopIteration:
                done = True
        if not pending:
            break
        ref = pending.popleft()
        try:
            yield Outcome(ray.get(ref))
        except ray.exceptions.RayError as exc:  # the task raised, or its worker died
            cause = getattr(exc, "cause", None)
            yield Outcome(None, _describe(exc), cause if isinstance(cause, Exception) else exc)


def task_overhead_s(n: int = 200, address: str | None = None) -> float:
    """Seconds per empty task round trip on the running Ray (submitted together, then awaited)."""
    import time

    ray = start_ray(address)
    noop = ray.remote(num_cpus=0.01)(_noop)
    ray.get([noop.remote(0) for _ in range(10)])  # warm the workers
    t0 = time.perf_counter()
    ray.get([noop.remote(i) for i in range(n)])
    return (time.perf_counter() - t0) / n


def _noop(x: int) -> int:
    return x


def shutdown() -> None:
    """Stop the Ray this process started (a no-op without one)."""
    try:
        import ray
    except ImportError:
        return
    if ray.is_initialized():
        ray.shutdown()
