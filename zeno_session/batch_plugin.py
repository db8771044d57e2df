"""The Dask worker plugin of a batch (SPEC §12): each worker prepares itself when it joins
(caps its threads, imports the engine), before its first item.

A module of its own because a plugin must subclass `distributed`'s WorkerPlugin (Dask refuses
duck-typed plugins) and `zeno_session.batch` does not import Dask until a batch runs. What a
worker does is `batch.prepare_worker`, handed in (pickled by name), so this module needs no
import of `batch`.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

from distributed.diagnostics.plugin import WorkerPlugin


def host_of(address: str) -> str:
    """'tcp://10.0.0.5:40123' -> '10.0.0.5' (IPv6 brackets kept)."""
    rest = address.split("://", 1)[-1]
    return rest.rsplit(":", 1)[0] if ":" in rest else rest


class WorkerSetup(WorkerPlugin):
    """On each worker: `prepare(n)`, n = how many workers share its host (counted in
    `workers_by_host` when the batch starts; 1 for a host not counted)."""

    name = "zeno-session-worker-setup"

    def __init__(self, prepare: Callable[[int], None],
                 workers_by_host: dict[str, int] | None = None) -> None:
        self.prepare = prepare
        self.workers_by_host = dict(workers_by_host or {})

    def setup(self, worker: Any = None) -> None:
        host = host_of(getattr(worker, "address", "") or "")
        self.prepare(self.workers_by_host.get(host, 1))
