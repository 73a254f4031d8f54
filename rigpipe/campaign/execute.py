"""Run a campaign: each recording ingested and derived into its own store on an executor.

- The work of one recording is :func:`process_job` (picklable, top level: it runs in a local
  worker process or on a dask worker): :func:`rigpipe.ingest_api.ingest` (read, clean, store,
  derive, ``recording.rrd``; each stage only when the store has not completed it), then the
  store's campaign rows (:func:`rigpipe.campaign.table.store_rows`).
- Up-to-date stores are skipped before anything is submitted (:func:`is_current`): the store's
  input SHA-256, rig description and rigpipe version match (the check ingest itself makes,
  :func:`rigpipe.ingest_api._up_to_date`) and its derive and rrd stages are done (the
  processing chain derive recorded; ``Store.stage_done``).
- A failure is caught in the worker and returned as that recording's outcome with its exit-code
  class (2 input error, 1 internal error); the other recordings go on.
- An interrupted campaign leaves finished stores complete and the interrupted one as ingest
  leaves it (no half-written store: temporary folder + rename, stages recorded last); the next
  run skips the finished ones and completes the rest.
"""
from __future__ import annotations

import time
import traceback
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable

from rigpipe.errors import InputError

#: exit-code class of a failed recording
EXIT_CLASSES = {2: "input error", 1: "internal error"}


@dataclass
class Outcome:
    """What happened to one recording: ``status`` ok (processed now), skipped (up to date) or
    failed (``exit_code`` 2 input error / 1 internal error, ``error`` one line)."""

    index: int
    input: str
    store: str
    status: str
    exit_code: int = 0
    error: str = ""
    seconds: float = 0.0
    rows: list[dict] = field(default_factory=list)

    @property
    def error_class(self) -> str:
        return EXIT_CLASSES.get(self.exit_code, "")

    def as_dict(self) -> dict:
        return {"index": self.index, "input": self.input, "store": self.store, "status": self.status,
                "exit_code": self.exit_code, "error_class": self.error_class, "error": self.error,
                "seconds": round(self.seconds, 4)}


def is_current(entry) -> bool:
    """Whether ``entry.store`` is an up-to-date, completely processed store of ``entry.input``
    (same input SHA-256, rig description and rigpipe version as ingest would use; derive and rrd
    done). Anything unreadable counts as not current: the worker then reports it."""
    from rigpipe.ingest_api import _up_to_date, resolve_rig
    from rigpipe.io.base import open_reader
    from rigpipe.store import Store, sha256_file

    store = Path(entry.store)
    if not (store / "manifest.json").is_file() or not Path(entry.input).is_file():
        return False
    try:
        st = Store.open(store)
        rig = resolve_rig(open_reader(Path(entry.input)), entry.rig)
        return (_up_to_date(st, sha256_file(entry.input), rig) and st.stage_done("store")
                and st.stage_done("derive") and (st.stage("derive").get("status") == "failed" or st.stage_done("rrd")))
    except (InputError, OSError, KeyError, ValueError):
        return False


def process_job(job: dict) -> Outcome:
    """Ingest + derive one recording (``job``: index, input, store, rig, force) and return its
    :class:`Outcome` with its campaign rows; never raises for one recording's failure."""
    from rigpipe.campaign.table import store_rows

    t0 = time.perf_counter()
    out = Outcome(job["index"], job["input"], job["store"], "ok")
    try:
        from rigpipe.ingest_api import ingest

        st = ingest(job["input"], rig=job.get("rig"), out=job["store"], force=bool(job.get("force")), quiet=True)
        out.rows = store_rows(st.path)
    except InputError as exc:
        out.status, out.exit_code, out.error = "failed", 2, " ".join(str(exc).split())
    except Exception as exc:  # noqa: BLE001 - one recording's internal error must not stop the others
        last = traceback.extract_tb(exc.__traceback__)[-1:] or [None]
        at = f" at {Path(last[0].filename).name}:{last[0].lineno}" if last[0] is not None else ""
        out.status, out.exit_code = "failed", 1
        out.error = f"{type(exc).__name__}: {' '.join(str(exc).split())}{at}"
    out.seconds = time.perf_counter() - t0
    return out


def _stamp(store: str) -> int | None:
    try:
        return (Path(store) / "manifest.json").stat().st_mtime_ns
    except OSError:
        return None


def _finished(job: dict) -> bool:
    """Whether the store of a submitted job has been (re)written and completed since submission."""
    from rigpipe.store import Store

    if _stamp(job["store"]) == job["_stamp"]:
        return False
    try:
        st = Store.open(job["store"])
    except InputError:
        return False
    return st.stage_done("derive") and (st.stage("derive").get("status") == "failed" or st.stage_done("rrd"))


def run_campaign(campaign, executor, *, force: bool = False,
                 progress: Callable[[int, int], None] | None = None,
                 cached_rows: Callable[[str], list[dict] | None] | None = None,
                 status: Callable[[int, str], None] | None = None) -> list[Outcome]:
    """Process every entry of ``campaign`` (stores assigned) on ``executor``; returns one
    :class:`Outcome` per entry, in campaign order.

    progress : callable(done, total) over all entries (skipped ones count at once)
    cached_rows : callable(store path) -> rows of an earlier campaign table for an up-to-date
        store, or None (then they are read from the store)
    status : callable(entry index, "skipped" | "done" | "ok" | "failed") while the campaign runs:
        skipped ones first, "done" when a worker's store is complete (seen from the parent on
        each completion; a failure shows only at the end), then every outcome
    """
    from rigpipe.campaign.table import store_rows

    entries = campaign.entries
    outcomes: list[Outcome | None] = [None] * len(entries)
    jobs = []
    for i, e in enumerate(entries):
        t0 = time.perf_counter()
        if not force and is_current(e):
            rows = cached_rows(str(e.store)) if cached_rows else None
            if rows is None:
                try:
                    rows = store_rows(e.store)
                except InputError:
                    rows = None
            if rows is not None:
                outcomes[i] = Outcome(i, str(e.input), str(e.store), "skipped", rows=rows,
                                      seconds=time.perf_counter() - t0)
                if status:
                    status(i, "skipped")
                continue
        jobs.append({"index": i, "input": str(e.input), "store": str(e.store),
                     "rig": None if e.rig is None else str(e.rig), "force": force})
    n_skip = len(entries) - len(jobs)
    if progress:
        progress(n_skip, len(entries))
    if jobs:
        preload()
        stamps = {j["index"]: _stamp(j["store"]) for j in jobs}
        pending = list(jobs)

        def done_cb(d, t):
            if status:
                for j in list(pending):
                    if _finished({**j, "_stamp": stamps[j["index"]]}):
                        pending.remove(j)
                        status(j["index"], "done")
            if progress:
                progress(n_skip + d, len(entries))

        for o in executor.map(process_job, jobs, progress=done_cb if (progress or status) else None):
            outcomes[o.index] = o
            if status:
                status(o.index, o.status)
    return [o for o in outcomes if o is not None]


def preload() -> None:
    """Import what a worker needs before the local pool forks (each worker would otherwise import
    the readers, derive and rerun itself: seconds per worker on a cold start)."""
    import rigpipe.derive  # noqa: F401
    import rigpipe.ingest_api  # noqa: F401
    import rigpipe.viz.rerun_log  # noqa: F401
    from rigpipe.campaign import table  # noqa: F401


def exit_code(outcomes: list[Outcome]) -> int:
    """The campaign's exit code: 1 when any recording failed with an internal error, else 2 when
    any failed with an input error, else 0."""
    codes = {o.exit_code for o in outcomes}
    return 1 if 1 in codes else 2 if 2 in codes else 0
