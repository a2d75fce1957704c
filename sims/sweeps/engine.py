"""The engine: chunks of work on Dask workers, or in this process.

- ``scheduler=None`` (the default): an embedded ``LocalCluster`` of one single-threaded
  worker process per core (``workers=`` to choose), started and closed with the job. It is
  closed to everyone else: its scheduler and workers speak TLS with temporary credentials
  made for this run (``Security.temporary()``), so only this process can connect and submit
  code; they listen on random ports of 127.0.0.1; and their HTTP servers (which Dask starts
  whatever the dashboard setting) serve no routes at all unless ``dashboard=True``.
- ``scheduler="tls://host:8786"``: an existing cluster (its workers must have
  factorgraph-ai installed, the same version as the client). Its security is the cluster's
  own: the client takes the TLS settings of Dask's configuration (``distributed.comm.tls.*``,
  see docs/sweeps.md).
- ``scheduler="inline"``: no Dask at all, the chunks one after the other here (the
  reference the distributed results must equal, and the engine-overhead baseline).

A chunk that raises is retried (``retries``); a chunk whose worker dies is rescheduled by
Dask's scheduler on another worker. Results arrive in completion order with their index, so
callers store them by index and nothing depends on which worker finished first.
"""

from __future__ import annotations

import logging
import os
from collections.abc import Callable, Iterator, Sequence
from contextlib import contextmanager
from dataclasses import dataclass
from typing import Any

__all__ = ["EngineOptions", "Engine", "open_engine", "EngineError"]

INLINE = "inline"


class EngineError(ValueError):
    """The engine cannot start or reach its scheduler (the message says which and why)."""


@dataclass(frozen=True)
class EngineOptions:
    """Where chunks run: ``scheduler`` (None, "inline" or an address), ``workers`` for the
    embedded cluster (default: the machine's cores) and ``retries`` per chunk."""

    scheduler: str | None = None
    workers: int | None = None
    retries: int = 2
    dashboard: bool = False

    def __post_init__(self) -> None:
        if self.workers is not None and self.workers < 1:
            raise EngineError(f"--workers must be >= 1, got {self.workers}")
        s = self.scheduler
        if s is not None and s != INLINE and "://" not in s:
            raise EngineError(f"--scheduler takes an address like tcp://host:8786 or 'inline', got {s!r}")


class Engine:
    """Runs ``fn(*args)`` for each task; :meth:`map` yields ``(index, result)`` as they finish."""

    def __init__(self, client: Any = None, retries: int = 2) -> None:
        self.client = client
        self.retries = retries

    @property
    def workers(self) -> int:
        """How many workers the chunks are spread over (1 in this process)."""
        if self.client is None:
            return 1
        return len(self.client.scheduler_info(n_workers=-1)["workers"])

    def map(self, fn: Callable[..., Any], tasks: Sequence[tuple]) -> Iterator[tuple[int, Any]]:
        if self.client is None:
            for i, args in enumerate(tasks):
                yield i, fn(*args)
            return
        yield from self._distributed(fn, tasks)

    def _distributed(self, fn: Callable[..., Any], tasks: Sequence[tuple]) -> Iterator[tuple[int, Any]]:
        from distributed import as_completed

        futures = [self.client.submit(fn, *args, retries=self.retries, pure=False) for args in tasks]
        index = {f.key: i for i, f in enumerate(futures)}
        try:
            for future in as_completed(futures):
                yield index[future.key], future.result()
        finally:  # Ctrl-C or an error: stop what has not finished (what has is the caller's)
            self.client.cancel([f for f in futures if not f.done()])


#: Dask's HTTP routes, emptied: the embedded cluster's HTTP servers then answer nothing
_NO_HTTP: dict[str, list[str]] = {
    "distributed.scheduler.http.routes": [],
    "distributed.worker.http.routes": [],
}


def _local_cluster(workers: int | None, dashboard: bool = False) -> Any:
    import dask
    from distributed import LocalCluster
    from distributed.security import Security

    n = workers or os.cpu_count() or 1
    with dask.config.set({} if dashboard else _NO_HTTP):  # the nannies copy the config they start with
        return LocalCluster(
            n_workers=n,
            threads_per_worker=1,  # one chunk per process: a chunk is one array program
            processes=True,
            host="127.0.0.1",
            protocol="tls://",
            security=Security.temporary(),  # this run's own key and certificate, in memory only
            scheduler_port=0,
            # Dask's scheduler listens on 8787 when given no dashboard address: a random port
            # instead, with no routes (above) unless the dashboard was asked for
            dashboard_address="127.0.0.1:0",
            scheduler_kwargs={"dashboard": dashboard},
            worker_dashboard_address=None,
            silence_logs=logging.ERROR,
        )


@contextmanager
def open_engine(options: EngineOptions | None = None) -> Iterator[Engine]:
    """The engine of ``options`` for the duration of a job (an embedded cluster is closed after)."""
    options = options or EngineOptions()
    if options.scheduler == INLINE:
        yield Engine(None, options.retries)
        return
    from distributed import Client

    cluster = _local_cluster(options.workers, options.dashboard) if options.scheduler is None else None
    try:
        client = Client(cluster if cluster is not None else options.scheduler, timeout="20s")
    except OSError as exc:
        if cluster is not None:
            cluster.close()
        raise EngineError(f"cannot reach the scheduler {options.scheduler}: {exc}") from None
    if cluster is not None and options.dashboard:
        print(f"Dask dashboard: {cluster.dashboard_link}", flush=True)
    try:
        yield Engine(client, options.retries)
    finally:
        client.close()
        if cluster is not None:
            cluster.close()
