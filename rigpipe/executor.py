"""The one executor interface for everything that runs in parallel: speed sweeps, design maps,
optimisation, derive's blocks of a long recording and campaigns (``map(fn, items) -> list``).

- :class:`LocalExecutor` — local processes (default, one per core; ``workers=1`` runs in-process);
- :class:`DaskExecutor` — a ``dask.distributed`` cluster by scheduler address
  (``tcp://host:8786``) or an existing ``Client``/``LocalCluster``.

A base module: numpy-free, imports nothing of rigpipe but :mod:`rigpipe.errors`.
"""
from __future__ import annotations

import os
from typing import Any, Callable, Protocol, Sequence

from rigpipe.errors import InputError


class Executor(Protocol):
    """What a sweep needs from an executor."""

    workers: int

    def map(self, fn: Callable, items: Sequence, progress: Callable[[int, int], None] | None = None) -> list: ...


class LocalExecutor:
    """Local worker processes (``concurrent.futures.ProcessPoolExecutor``,
    fork start where available). ``workers=1`` runs in this process."""

    def __init__(self, workers: int | None = None):
        self.workers = max(1, int(workers or os.cpu_count() or 1))

    def map(self, fn, items, progress=None):
        items = list(items)
        if self.workers == 1 or len(items) <= 1:
            out = []
            for i, it in enumerate(items):
                out.append(fn(it))
                if progress:
                    progress(i + 1, len(items))
            return out
        import multiprocessing as mp
        from concurrent.futures import ProcessPoolExecutor, as_completed

        ctx = mp.get_context("fork") if "fork" in mp.get_all_start_methods() else None
        out: list[Any] = [None] * len(items)
        with ProcessPoolExecutor(max_workers=self.workers, mp_context=ctx) as pool:
            futs = {pool.submit(fn, it): i for i, it in enumerate(items)}
            for done, f in enumerate(as_completed(futs), 1):
                out[futs[f]] = f.result()
                if progress:
                    progress(done, len(items))
        return out


class DaskExecutor:
    """A ``dask.distributed`` cluster: ``address`` (scheduler, e.g.
    ``tcp://10.0.0.5:8786``), or an existing ``distributed.Client`` /
    ``LocalCluster`` as ``client``."""

    def __init__(self, address: str | None = None, client=None):
        from distributed import Client

        if client is None and address is None:
            raise InputError("--scheduler: a dask scheduler address is needed (e.g. tcp://host:8786)")
        self._own = False
        if client is None:
            try:
                client = Client(address, timeout="10s")
            except (OSError, TimeoutError) as exc:
                raise InputError(f"--scheduler {address}: cannot connect to the dask scheduler ({exc})") from None
            self._own = True
        elif not isinstance(client, Client):  # a cluster object
            client = Client(client)
            self._own = True
        self.client = client
        self.workers = max(1, sum(w.get("nthreads", 1) for w in client.scheduler_info()["workers"].values()))

    def map(self, fn, items, progress=None):
        from distributed import as_completed

        items = list(items)
        futs = self.client.map(fn, items, pure=False)
        index = {f.key: i for i, f in enumerate(futs)}
        out: list[Any] = [None] * len(items)
        for done, f in enumerate(as_completed(futs), 1):
            out[index[f.key]] = f.result()
            if progress:
                progress(done, len(items))
        return out

    def close(self):
        if self._own:
            self.client.close()


def make_executor(scheduler: str | None = None, workers: int | None = None) -> Executor:
    """Local processes by default; a dask cluster when a scheduler address is given."""
    if scheduler:
        return DaskExecutor(scheduler)
    return LocalExecutor(workers)
