"""The channel store: clean-up at ingest, one Parquet file per channel, a manifest.

Layout of ``<stem>.rigpipe/``::

    manifest.json               input path + SHA-256, rigpipe version, rig description,
                                per-channel summary and clean-up counts
    channels/<sensor>.parquet   int64 ``time_ns`` + value columns; unit, kind and
                                calibration in the Parquet schema metadata (key b"rigpipe")

Clean-up (:func:`clean_channel`), each step counted, nothing altered silently:

1. stable sort by time within the reorder window (``out_of_order_fixed``: the number of
   backward time steps repaired; rig ``[recording] reorder_window_s``, default 2 s);
2. drop exact duplicates (same time and same values); same time with different
   values is kept and counted as ``conflicting_duplicates``;
3. counter rollover unwrapped modulo the counter's range (:func:`unwrap_counter`,
   any range, not only powers of two): edge ticks forward only, position counts
   signed (a step of less than half the range either way); ``rollovers_unwrapped``
   = ``rollovers_forward`` + ``rollovers_backward``;
4. gaps longer than 1.5 x the nominal period, missing encoder edges, dropped blocks;
5. NaN and saturated values flagged in a ``flags`` column (bit 0 NaN, bit 1 saturated).

The clean-up streams (:mod:`rigpipe.store_writer`): the channels arrive as fragments
(:func:`write_store_stream`; :func:`write_store` for a whole ReadResult) and are written
as Parquet row groups, one writer per channel, in memory bounded by the window and the
row-group size. The store is written into a temporary folder beside the target and renamed into
place. Re-running on the same input and rig gives the same bytes (no wall-clock
time is stored); ``force=True`` rebuilds.

Stages. ``manifest["stages"]`` records which stages completed, each with the hash of
what it was made from: ``store`` (this module; the hash of input SHA-256, rig text,
rigpipe version and reader), ``derive`` (derived.parquet, metrics.json, spectra.parquet;
made from a store hash with a processing chain) and ``rrd`` (recording.rrd; made from a
derive hash). A stage's outputs and its record are written under the store's lock
(:func:`rigpipe.fsutil.target_lock`); the record last, atomically, with the manifest.
:meth:`Store.writing_stage` first marks the stage ``started`` and drops the later ones, so
a kill leaves a stage visibly not done; an error removes the stage's outputs and records
``failed`` with the reason (``retry``: whether running again can help). A rerun of
``ingest`` completes the stages that are not done (:meth:`Store.stage_done`).
"""
from __future__ import annotations

import contextlib
import hashlib
import json
import os
import shutil
import tempfile
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from rigpipe.counters import unwrap_counter  # also importable from here (rigpipe.store.unwrap_counter)
from rigpipe.errors import InputError, did_you_mean
from rigpipe.fsutil import atomic_write_text  # noqa: F401  (re-exported: later stages write into a store)
from rigpipe.fsutil import output_errors, remove_stale, target_lock, temp_prefix, test_kill_point
from rigpipe.store_writer import (FLAG_NAN, FLAG_SATURATED, GAP_FACTOR, ChannelCleaner,  # noqa: F401 (re-exported)
                                  MemorySink, ParquetSink, _dumps, _jsonable, reorder_window_ns)

FORMAT = "rigpipe-store"
FORMAT_VERSION = 1

#: The stages of a store, in order, and the files each writes inside it.
STAGES = ("store", "derive", "rrd")
STAGE_FILES = {"store": (), "derive": ("derived.parquet", "metrics.json", "spectra.parquet", "trends.parquet"),
               "rrd": ("recording.rrd",)}


# --------------------------------------------------------------------------- pure helpers
def sha256_file(path: str | Path, bufsize: int = 8 << 20) -> str:
    """SHA-256 hex digest of a file (streamed)."""
    h = hashlib.sha256()
    with open(path, "rb") as f:
        while True:
            b = f.read(bufsize)
            if not b:
                break
            h.update(b)
    return h.hexdigest()


@dataclass
class CleanChannel:
    """A channel after clean-up: columns ready for Parquet plus the counts."""

    name: str
    kind: str
    unit: str
    time_ns: np.ndarray
    columns: dict[str, np.ndarray]
    meta: dict[str, Any]
    summary: dict[str, Any] = field(default_factory=dict)


def clean_channel(raw, calibration=None) -> CleanChannel:
    """Apply the ingest clean-up to one whole :class:`rigpipe.io.base.RawChannel` (in memory).

    The same code as the store's streaming clean-up (:class:`rigpipe.store_writer.ChannelCleaner`)
    with the whole channel as one fragment.

    Parameters
    ----------
    raw : RawChannel
    calibration : rigpipe.rig.Calibration, optional
        For the counter range (encoders) and saturation limits.

    Returns
    -------
    CleanChannel with ``summary`` holding every count (see module docstring).
    """
    sink = MemorySink()
    c = ChannelCleaner(raw, calibration, sink, None)
    c.add(raw)
    s = c.finish()
    t, cols = sink.arrays()
    return CleanChannel(raw.name, raw.kind, raw.unit, t, cols, c.meta, s)


# --------------------------------------------------------------------------- writing
def write_store(raw, rig, out: str | Path, input_path: str | Path, force: bool = False,
                input_sha256: str | None = None, reader_name: str = "", progress=None) -> "Store":
    """The store of a whole :class:`~rigpipe.io.base.ReadResult` (each channel one fragment of
    :func:`write_store_stream`)."""
    needed = sum(int(np.asarray(a).nbytes) for rc in raw.channels for a in (rc.time_ns, *rc.columns.values()))
    return write_store_stream(iter(raw.channels), lambda samples: raw, rig, out, input_path, force=force,
                              input_sha256=input_sha256, reader_name=reader_name, progress=progress,
                              needed_bytes=needed)


def write_store_stream(fragments, finish_read, rig, out: str | Path, input_path: str | Path, *, force: bool = False,
                       input_sha256=None, reader_name: str = "", progress=None,
                       needed_bytes: int | None = None) -> "Store":
    """The store stage under the target's lock (see :func:`_write_store`), after removing the
    stale temporaries of earlier runs; an OSError of the environment (full disk, read-only)
    is one-line InputError naming the path and the space needed (default: the input's size)."""
    out = Path(out)
    with target_lock(out):
        remove_stale(out.parent if str(out.parent) else ".", out.name)
        if needed_bytes is None:
            needed_bytes = Path(input_path).stat().st_size
        with output_errors(out, needed_bytes):
            return _write_store(fragments, finish_read, rig, out, input_path, force, input_sha256, reader_name,
                                progress)


def _write_store(fragments, finish_read, rig, out: str | Path, input_path: str | Path, force: bool = False,
                 input_sha256=None, reader_name: str = "", progress=None) -> "Store":
    """Clean the channel fragments and write the store folder ``out`` atomically.

    Parameters
    ----------
    fragments : iterable of rigpipe.io.base.RawChannel, pieces of each channel's stream in
        arrival order (:meth:`rigpipe.io.base.Reader.iter_blocks`; a whole channel is one piece)
    finish_read : callable(samples) -> rigpipe.io.base.ReadResult, called once the fragments
        are exhausted with ``{channel: samples read}``: the reader's warnings, unknown topics and
        stats (it may raise, e.g. :func:`check_declared_data`)
    rig : rigpipe.rig.Rig (``[recording] reorder_window_s``: the reorder window)
    out : path of the store folder (``<stem>.rigpipe``)
    input_path : the recording (hashed unless ``input_sha256`` is given: a str, or a callable
        returning it, called when the hash is needed, e.g. a future's ``result``)
    force : rebuild even when an up-to-date store exists
    progress : callable(done, total), optional, called per channel completed

    Returns
    -------
    Store. When ``out`` already holds a store of the same input (SHA-256), rig text
    and rigpipe version, it is returned unchanged (idempotent) unless ``force``.

    Raises
    ------
    InputError if ``out`` exists and is not a rigpipe store (never overwritten), or
    is a store of another input and ``force`` is false.
    """
    import rigpipe

    out = Path(out)
    input_path = Path(input_path)

    def sha_now() -> str:
        if callable(input_sha256):
            return input_sha256()
        return input_sha256 or sha256_file(input_path)

    if out.exists() and not force:
        existing = _existing_manifest(out)
        if existing is None:
            raise InputError(f"{out}: exists and is not a rigpipe store; choose another --out")
        sha = sha_now()
        if (existing.get("input", {}).get("sha256") == sha
                and existing.get("rig", {}).get("text") == rig.text
                and existing.get("rigpipe_version") == rigpipe.__version__):
            return Store.open(out)
        raise InputError(stale_store_message(out, existing, input_path, sha, rig.text))
    if out.exists() and force and _existing_manifest(out) is None and any(out.iterdir()):
        raise InputError(f"{out}: exists and is not a rigpipe store; refusing to replace it")

    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=temp_prefix(out.name), dir=out.parent))
    cleaners: dict[str, ChannelCleaner] = {}
    writes = ThreadPoolExecutor(max_workers=1)          # row groups written while decoding goes on
    try:
        os.chmod(tmp, 0o777 & ~_umask())                 # the usual folder mode, not mkdtemp's 0700
        (tmp / "channels").mkdir()
        window = reorder_window_ns(rig)
        for frag in fragments:
            c = cleaners.get(frag.name)
            if c is None:
                cal = None
                try:
                    cal = rig.sensor(frag.name).calibration
                except InputError:
                    pass
                c = ChannelCleaner(frag, cal, ParquetSink(tmp / "channels" / f"{frag.name}.parquet", executor=writes),
                                   window, str(input_path))
                cleaners[frag.name] = c
            c.add(frag)
            if c.n:
                test_kill_point("store_stream")             # rows of a channel written, the input not read
        raw = finish_read({name: c.n_in for name, c in cleaners.items()})
        chans: dict[str, Any] = {}
        done = [0]

        def finish(item):
            name, c = item
            entry = dict(c.finish())
            entry["file"] = f"channels/{name}.parquet"
            entry["columns"] = ["time_ns"] + c.columns
            entry["meta"] = c.meta
            test_kill_point("store")
            return name, entry

        # the last rows and the gap scans of the channels, two at a time (numpy and Arrow release the GIL)
        with ThreadPoolExecutor(max_workers=min(2, max(1, len(cleaners)))) as pool:
            for name, entry in pool.map(finish, list(cleaners.items())):
                chans[name] = entry
                done[0] += 1
                if progress is not None:
                    progress(done[0], len(cleaners))
        manifest = {
            "format": FORMAT,
            "format_version": FORMAT_VERSION,
            "rigpipe_version": rigpipe.__version__,
            "input": {"path": str(input_path.resolve()), "sha256": sha_now(),
                      "size_bytes": input_path.stat().st_size, "reader": reader_name},
            "rig": {"source": rig.source, "text": rig.text, "parsed": rig.as_dict()},
            "reader": {"warnings": list(raw.warnings), "unknown": dict(raw.unknown), "stats": raw.stats},
            "channels": chans,
            "time_origin_ns": _time_origin_ns(chans),
        }
        manifest["stages"] = {"store": {"status": "done", "hash": store_hash(manifest)}}
        (tmp / "manifest.json").write_text(_dumps(manifest))
        _replace_dir(tmp, out)
    except BaseException:
        for c in cleaners.values():
            c.sink.abort()
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    finally:
        writes.shutdown(wait=True)
    return Store.open(out)


def _time_origin_ns(chans: dict) -> int | None:
    """The recording's first device time (int64 ns) over all channels: the origin every float
    time derived from the store is relative to (``time_origin_ns`` in the manifest)."""
    starts = [int(e["t_start_ns"]) for e in chans.values() if e.get("t_start_ns") is not None]
    return min(starts) if starts else None


def _umask() -> int:
    u = os.umask(0)
    os.umask(u)
    return u


def store_hash(manifest: dict) -> str:
    """The hash the store stage is made from: input SHA-256, rig text, rigpipe version, reader."""
    key = [manifest.get("input", {}).get("sha256"), manifest.get("rig", {}).get("text"),
           manifest.get("rigpipe_version"), manifest.get("input", {}).get("reader")]
    return stage_hash(key)


def stage_hash(obj) -> str:
    """A short SHA-256 (16 hex digits) of ``obj``'s canonical JSON: what a stage was made from."""
    return hashlib.sha256(_dumps(obj).encode()).hexdigest()[:16]


def stale_store_message(out: Path, existing: dict, input_path: str | Path, sha: str, rig_text: str) -> str:
    """Why ``out`` cannot be reused, with an action that destroys nothing of another input.

    The store of another input (another file: both path and SHA-256 differ) is never offered
    to ``--force``; a store of this same file made from other bytes, rig or version is.
    """
    inp = existing.get("input", {})
    other = inp.get("path")
    same_file = other is not None and Path(other) == Path(input_path).resolve()
    if inp.get("sha256") != sha and not same_file:
        return (f"{out}: holds the store of another input ({other}, SHA-256 {str(inp.get('sha256'))[:12]}…); "
                "choose another --out for this one")
    why = ("made from other bytes (the file changed since)" if inp.get("sha256") != sha else
           "made with another rig description" if existing.get("rig", {}).get("text") != rig_text else
           f"made by rigpipe {existing.get('rigpipe_version')}")
    return f"{out}: holds a store of this input {why}; use --force to rebuild"


def check_declared_data(raw, rig, path: str | Path, salvage: bool = False,
                        samples: dict[str, int] | None = None) -> None:
    """A store must hold data for every sensor the rig declares (results that look like success
    but are empty are refused). ``samples``: ``{channel: samples read}`` counted while streaming
    (default: the sizes of ``raw.channels``).

    Raises InputError naming the sensors without samples; under ``salvage`` they are a warning
    with the counts (added to ``raw.warnings``), and an InputError only when nothing at all
    was recovered.
    """
    have = samples if samples is not None else {c.name: int(np.asarray(c.time_ns).size) for c in raw.channels}
    empty = [s.name for s in rig.sensors if have.get(s.name, 0) == 0]
    if not empty:
        return
    total = sum(have.values())
    what = ", ".join(f"{n} ({'0 samples' if n in have else 'no channel'})" for n in empty)
    declared = len(rig.sensors)
    if not salvage:
        raise InputError(f"{path}: no data for {len(empty)} of the {declared} sensors the rig declares: {what}; "
                         f"check their topic/bus/id in the rig description (--salvage keeps the others)")
    if total == 0:
        raise InputError(f"{path}: nothing recovered: 0 samples for all {declared} sensors the rig declares "
                         f"(--salvage)")
    kept = declared - len(empty)
    raw.warnings.append(f"no data recovered for {len(empty)} of the {declared} sensors the rig declares: {what}; "
                        f"{total} samples kept for the other {kept}")


def _existing_manifest(out: Path) -> dict | None:
    m = out / "manifest.json"
    if not out.is_dir() or not m.is_file():
        return None
    try:
        d = json.loads(m.read_text())
    except (OSError, ValueError):
        return None
    return d if d.get("format") == FORMAT else None


def _replace_dir(tmp: Path, out: Path) -> None:
    """Rename ``tmp`` to ``out``; an existing ``out`` is moved aside first, then removed."""
    if out.exists():
        old = out.parent / f".{out.name}.old-{os.getpid()}"
        os.replace(out, old)
        try:
            os.replace(tmp, out)
        except BaseException:
            os.replace(old, out)
            raise
        shutil.rmtree(old, ignore_errors=True)
    else:
        os.replace(tmp, out)


# --------------------------------------------------------------------------- reading
class Store:
    """A channel store on disk (read side).

    >>> st = Store.open("recordings/demo.rigpipe")        # doctest: +SKIP
    >>> st.channel_names                                   # doctest: +SKIP
    ['enc_pinion', 'enc_gear', 'acc_pinion', ...]
    >>> st.frame("acc_pinion").head()                      # doctest: +SKIP
    """

    def __init__(self, path: Path, manifest: dict):
        self.path = Path(path)
        self.manifest = manifest
        self._rig = None

    @classmethod
    def open(cls, path: str | Path) -> "Store":
        path = Path(path)
        m = _existing_manifest(path)
        if m is None:
            raise InputError(f"{path}: not a rigpipe store (no valid manifest.json)")
        return cls(path, m)

    def __repr__(self) -> str:
        return f"Store({str(self.path)!r}, channels={self.channel_names})"

    @property
    def rig(self):
        """The rig description (rigpipe.rig.Rig) the store was made with."""
        if self._rig is None:
            from rigpipe.rig import parse_rig

            r = self.manifest["rig"]
            base = Path(self.manifest["input"]["path"]).parent
            self._rig = parse_rig(r["text"], r.get("source") or "rig.toml", base)
        return self._rig

    @property
    def time_origin_ns(self) -> int:
        """int64 ns origin of every float time derived from this store: the recording's first
        device time (manifest ``time_origin_ns``; a store written before it: the earliest
        channel start; 0 for a store without samples)."""
        v = self.manifest.get("time_origin_ns")
        if v is None:
            v = _time_origin_ns(self.manifest.get("channels", {}))
        return int(v or 0)

    @property
    def channel_names(self) -> list[str]:
        return list(self.manifest["channels"])

    @property
    def input_sha256(self) -> str:
        return self.manifest["input"]["sha256"]

    def _entry(self, name: str) -> dict:
        try:
            return self.manifest["channels"][name]
        except KeyError:
            raise InputError(f"{self.path}: no channel {name!r}{did_you_mean(name, self.channel_names)}; "
                             f"channels: {', '.join(self.channel_names)}") from None

    def table(self, name: str, columns: list[str] | None = None):
        """The channel as a pyarrow Table."""
        import pyarrow.parquet as pq

        return pq.read_table(self.path / self._entry(name)["file"], columns=columns)

    def frame(self, name: str, columns: list[str] | None = None):
        """The channel as a pandas DataFrame."""
        return self.table(name, columns).to_pandas()

    def arrays(self, name: str) -> dict[str, np.ndarray]:
        """The channel's columns as numpy arrays (zero-copy where Arrow allows)."""
        t = self.table(name)
        return {c: t.column(c).to_numpy() for c in t.column_names}

    def read_range(self, name: str, start_ns: int | None = None, stop_ns: int | None = None,
                   columns: list[str] | None = None) -> dict[str, np.ndarray]:
        """The rows of a channel with ``start_ns <= time_ns < stop_ns`` (int64 device ns; None: open
        end) as numpy arrays, reading only the Parquet row groups whose ``time_ns`` statistics
        overlap the range (a store's channels are sorted by time), so a block of a long recording
        costs memory in proportion to the block, not the recording. ``columns`` default: all
        (``time_ns`` is always included)."""
        import pyarrow as pa
        import pyarrow.parquet as pq

        pf = pq.ParquetFile(self.path / self._entry(name)["file"])
        names = pf.schema_arrow.names
        cols = names if columns is None else ["time_ns"] + [c for c in columns if c != "time_ns"]
        ti = names.index("time_ns")
        lo = None if start_ns is None else int(start_ns)
        hi = None if stop_ns is None else int(stop_ns)
        groups = []
        for g in range(pf.metadata.num_row_groups):
            st = pf.metadata.row_group(g).column(ti).statistics
            if st is not None and st.has_min_max:
                if (hi is not None and int(st.min) >= hi) or (lo is not None and int(st.max) < lo):
                    continue
            groups.append(g)
        tab = pf.read_row_groups(groups, columns=cols) if groups else pf.schema_arrow.empty_table().select(cols)
        t = tab.column("time_ns").to_numpy()
        a = 0 if lo is None else int(np.searchsorted(t, lo, side="left"))
        b = t.size if hi is None else int(np.searchsorted(t, hi, side="left"))
        tab = tab.slice(a, b - a)
        return {c: tab.column(c).to_numpy() for c in cols if isinstance(tab.column(c), (pa.ChunkedArray, pa.Array))}

    def meta(self, name: str) -> dict:
        """Summary, clean-up counts, unit, calibration and source details of a channel."""
        import pyarrow.parquet as pq

        e = dict(self._entry(name))
        md = pq.read_schema(self.path / e["file"]).metadata or {}
        if b"rigpipe" in md:
            pm = json.loads(md[b"rigpipe"])
            e["calibration"] = pm.get("calibration")
            e["unit"] = pm.get("unit", e.get("unit"))
        return e

    def file(self, name: str) -> Path:
        """Path for a later stage's output inside the store (e.g. ``derived.parquet``)."""
        return self.path / name

    def update_manifest(self, *, drop: tuple[str, ...] = (), **entries) -> None:
        """Add or replace top-level manifest entries (e.g. ``processing_chain``), atomically.

        Under the store's lock, onto the manifest as it is on disk (what another process
        recorded meanwhile is kept); ``drop`` removes entries."""
        with target_lock(self.path):
            m = _existing_manifest(self.path) or self.manifest
            for k in drop:
                m.pop(k, None)
            m.update(entries)
            atomic_write_text(self.path / "manifest.json", _dumps(m))
            self.manifest = m

    # ------------------------------------------------------------------ stages
    def stage(self, name: str) -> dict:
        """The manifest record of stage ``name`` (``{}`` when it never ran)."""
        return dict((self.manifest.get("stages") or {}).get(name) or {})

    def stage_done(self, name: str) -> bool:
        """Whether stage ``name`` completed from what the store holds now: ``derive`` from this
        store (its hash), ``rrd`` from the current derive (its hash); a failure that running
        again cannot fix (``retry`` false, e.g. a recording too short to derive) counts as done."""
        rec = self.stage(name)
        status = rec.get("status")
        if name == "store" and "stages" not in self.manifest:
            status = "done"
        if status not in ("done", "failed") or (status == "failed" and rec.get("retry", True)):
            return False
        if name == "store":                  # a store of before the stages record was written whole
            return "stages" not in self.manifest or rec.get("hash") == store_hash(self.manifest)
        prev = STAGES[STAGES.index(name) - 1]
        return self.stage_done(prev) and rec.get("from") == self.stage(prev).get("hash")

    def _set_stages(self, stage: str, record: dict | None, entries: dict | None = None,
                    drop: tuple[str, ...] = ()) -> None:
        st = dict(self.manifest.get("stages") or {})
        for later in STAGES[STAGES.index(stage) + 1:] if record is None or record.get("status") != "done" else ():
            st.pop(later, None)
        if record is None:
            st.pop(stage, None)
        else:
            st[stage] = record
        self.update_manifest(stages=st, drop=drop, **(entries or {}))

    def fail_stage(self, stage: str, exc: BaseException, *, entries: dict | None = None) -> None:
        """Record that ``stage`` failed and why (an InputError: ``retry`` false, the same input fails again)."""
        retry = not isinstance(exc, InputError) or getattr(exc, "retry", False)
        msg = str(exc) if isinstance(exc, InputError) else f"internal error: {type(exc).__name__}: {exc}"
        rec = {"status": "failed", "error": msg, "retry": bool(retry)}
        if stage != "store":
            rec["from"] = self.stage(STAGES[STAGES.index(stage) - 1]).get("hash")
        with contextlib.suppress(OSError, InputError):   # the record is best effort on a full disk
            self._set_stages(stage, rec, entries)

    @contextlib.contextmanager
    def writing_stage(self, stage: str, made_from: Any, *, needed_bytes: int | None = None,
                      drop: tuple[str, ...] = (), after: str | None = None):
        """Write the outputs of ``stage`` (``derive`` or ``rrd``) inside the store, as one step.

        Under the store's lock: checks that the store is still the one opened (another run
        may have rebuilt it), removes stale temporaries, marks the stage ``started`` (dropping
        the later stages and their files, which no longer match, and the manifest entries
        ``drop`` that describe the outputs being replaced), yields a dict for the top-level manifest entries to record
        with the stage. On success the record ``{"status": "done", "hash", "from"}`` is
        written last; on any error the stage's files are removed, ``failed`` is recorded with
        the reason, and an OSError of the environment becomes an InputError. ``after``: the
        hash the previous stage must have (the outputs were computed from it), else InputError.
        """
        with target_lock(self.path):
            now = _existing_manifest(self.path)
            if now is None or store_hash(now) != store_hash(self.manifest):
                raise InputError(f"{self.path}: the store was rebuilt or removed by another rigpipe run while "
                                 f"this one was working on it; run again")
            self.manifest = now
            remove_stale(self.path)
            prev = self.stage(STAGES[STAGES.index(stage) - 1]).get("hash")
            if after is not None and after != prev:
                raise InputError(f"{self.path}: the {STAGES[STAGES.index(stage) - 1]} stage changed (another "
                                 f"rigpipe run) since these {stage} outputs were computed; run again")
            record = {"status": "done", "from": prev, "hash": stage_hash([prev, made_from])}
            entries: dict[str, Any] = {}
            try:
                for later in STAGES[STAGES.index(stage) + 1:]:
                    for f in STAGE_FILES[later]:
                        (self.path / f).unlink(missing_ok=True)
                self._set_stages(stage, {"status": "started", "from": prev}, drop=drop)
                with output_errors(self.path / (STAGE_FILES[stage] or ("manifest.json",))[0], needed_bytes):
                    yield entries
                    self._set_stages(stage, record, entries)
            except BaseException as exc:
                for f in STAGE_FILES[stage]:
                    with contextlib.suppress(OSError):
                        (self.path / f).unlink()
                if isinstance(exc, Exception):
                    self.fail_stage(stage, exc)
                raise

    def summary_rows(self) -> list[dict]:
        """One dict per channel with the headline counts (for tables and --json)."""
        rows = []
        for name, e in self.manifest["channels"].items():
            rows.append({"channel": name, **{k: e.get(k) for k in (
                "kind", "unit", "samples", "duration_s", "nominal_rate_hz", "measured_rate_hz", "gaps",
                "duplicates_removed", "out_of_order_fixed", "rollovers_unwrapped", "rollovers_forward",
                "rollovers_backward", "nan_flagged",
                "saturated_flagged", "dropped_blocks", "missing_edges")}})
        return rows
