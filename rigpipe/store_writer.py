"""Streaming clean-up and Parquet writing of store channels, in bounded memory.

One :class:`ChannelCleaner` per channel takes the channel's *fragments* (pieces of its stream
in arrival order, :meth:`rigpipe.io.base.Reader.iter_blocks`) and applies the store clean-up
of :mod:`rigpipe.store` as it goes, with the counts of a whole-record clean-up:

1. sort within a reorder window: fragments are merged into a pending buffer sorted by time
   (stable, so equal times keep their arrival order); what lies more than the window behind
   the latest time seen is final and goes on. A sample older than what already went on is
   beyond the window: :class:`~rigpipe.errors.InputError` naming the channel, the window and
   how far back the sample lies. ``out_of_order_fixed`` counts backward steps in arrival order;
2. duplicates against the previous row (carried across fragments);
3. counter rollover unwrapped with the last raw and unwrapped counter value carried over;
4. missing edges, dropped/repeated blocks (a set of block-number intervals, not the list),
   and, once the channel is complete, gaps: a pass over the written ``time_ns`` column
   (the median step, when there is no nominal rate, needs the whole channel);
5. NaN / saturation flags per row.

A whole record is one fragment: the same code (``rigpipe.store.clean_channel`` uses a
:class:`MemorySink`, the store a :class:`ParquetSink`, one ``pyarrow.parquet.ParquetWriter``
per channel writing row groups of at most :data:`ROW_GROUP_ROWS` rows).
"""
from __future__ import annotations

import json
from pathlib import Path
from typing import Any, Iterable, Iterator

import numpy as np

from rigpipe.counters import unwrap_counter
from rigpipe.errors import InputError

FLAG_NAN = 1
FLAG_SATURATED = 2
GAP_FACTOR = 1.5
MAX_LISTED_GAPS = 20
#: Rows per Parquet row group (and per pass of the gap scan): 1 Mi rows, 24 MB for an encoder channel.
ROW_GROUP_ROWS = 1 << 20
#: Default reorder window (s): samples may arrive up to this far behind the latest one of their channel.
REORDER_WINDOW_S = 2.0
_MEDIAN_STEPS = 100_000


def reorder_window_ns(rig) -> int:
    """The reorder window of a rig (``[recording] reorder_window_s``, default :data:`REORDER_WINDOW_S`), in ns."""
    table = getattr(rig, "table", None) or {}
    w = (table.get("recording") or {}).get("reorder_window_s", REORDER_WINDOW_S)
    return int(round(float(w) * 1e9))


def _jsonable(x):
    if isinstance(x, dict):
        return {str(k): _jsonable(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_jsonable(v) for v in x]
    if isinstance(x, np.generic):
        return x.item()
    if isinstance(x, np.ndarray):
        return x.tolist()
    if isinstance(x, Path):
        return str(x)
    return x


def _dumps(obj) -> str:
    return json.dumps(_jsonable(obj), indent=2, sort_keys=True, allow_nan=False, default=str) + "\n"


class BlockSet:
    """Block sequence numbers seen so far, as sorted disjoint intervals (memory: one pair per gap)."""

    def __init__(self):
        self.lo = np.empty(0, np.int64)
        self.hi = np.empty(0, np.int64)
        self.total = 0
        self.repeated = 0

    def add(self, blocks) -> None:
        b = np.asarray(blocks, np.int64)
        self.total += int(b.size)
        if not b.size:
            return
        u = np.unique(b)
        self.repeated += int(b.size - u.size)
        if self.lo.size:
            i = np.searchsorted(self.lo, u, side="right") - 1
            seen = (i >= 0) & (u <= self.hi[np.maximum(i, 0)])
            self.repeated += int(np.count_nonzero(seen))
            u = u[~seen]
        if not u.size:
            return
        brk = np.flatnonzero(np.diff(u) > 1) + 1            # runs of consecutive numbers
        lo = np.concatenate([self.lo, u[np.r_[0, brk]]])
        hi = np.concatenate([self.hi, u[np.r_[brk - 1, u.size - 1]]])
        order = np.argsort(lo, kind="stable")
        lo, hi = lo[order], hi[order]
        reach = np.maximum.accumulate(hi)
        start = np.r_[True, lo[1:] > reach[:-1] + 1]
        self.lo = lo[start]
        self.hi = np.maximum.reduceat(hi, np.flatnonzero(start))

    @property
    def dropped(self) -> int:
        return int(np.sum(self.lo[1:] - self.hi[:-1] - 1)) if self.lo.size > 1 else 0


class MemorySink:
    """Collects the cleaned rows in memory (``rigpipe.store.clean_channel``)."""

    def __init__(self):
        self.t: list[np.ndarray] = []
        self.cols: dict[str, list[np.ndarray]] = {}

    def open(self, dtypes: dict[str, np.dtype]) -> None:
        self.dtypes = dtypes
        self.cols = {k: [] for k in dtypes}

    def write(self, t: np.ndarray, cols: dict[str, np.ndarray]) -> None:
        self.t.append(t)
        for k, v in cols.items():
            self.cols[k].append(v)

    def arrays(self) -> tuple[np.ndarray, dict[str, np.ndarray]]:
        t = np.concatenate(self.t) if self.t else np.empty(0, np.int64)
        cols = {k: (np.concatenate(v) if v else np.empty(0, self.dtypes[k])) for k, v in self.cols.items()}
        self.t = [t]
        self.cols = {k: [v] for k, v in cols.items()}
        return t, cols

    def times(self) -> Iterator[np.ndarray]:
        yield self.arrays()[0]

    def close(self, metadata: dict[bytes, bytes]) -> None:
        pass


class ParquetSink:
    """Writes a channel file as row groups through one ``ParquetWriter`` (metadata added at close).

    ``executor`` (optional, one worker): row groups are encoded and written on it while the caller
    goes on decoding (Arrow releases the GIL); at most one row group per sink is in flight, so
    memory stays at two row groups per channel.
    """

    def __init__(self, path: Path, row_group_rows: int | None = None, executor=None):
        self.path = Path(path)
        self.rows = row_group_rows or ROW_GROUP_ROWS
        self.buf_t: list[np.ndarray] = []
        self.buf: dict[str, list[np.ndarray]] = {}
        self.n_buf = 0
        self.writer = None
        self.executor = executor
        self.inflight = None

    def open(self, dtypes: dict[str, np.dtype]) -> None:
        import pyarrow as pa
        import pyarrow.parquet as pq

        self.names = ["time_ns"] + list(dtypes)
        self.schema = pa.schema([pa.field("time_ns", pa.int64())]
                                + [pa.field(k, pa.from_numpy_dtype(d)) for k, d in dtypes.items()])
        # integer columns (times, ticks, indices) are near-monotonic: delta encoding is both the fastest
        # and the smallest; delta-packed columns gain little from snappy on top (left uncompressed)
        enc = {f.name: "DELTA_BINARY_PACKED" for f in self.schema
               if pa.types.is_integer(f.type) and f.type.bit_width >= 32}
        comp = {n: ("none" if n in enc else "snappy") for n in self.names}
        # store_schema=False: the Arrow schema is rebuilt from the Parquet schema and the key-value
        # metadata, which is only complete at close (a rate that changes late, for example)
        self.writer = pq.ParquetWriter(self.path, self.schema, use_dictionary=False, column_encoding=enc or None,
                                       compression=comp, write_statistics=["time_ns"], store_schema=False)
        self.buf = {k: [] for k in dtypes}

    def write(self, t: np.ndarray, cols: dict[str, np.ndarray]) -> None:
        self.buf_t.append(t)
        for k, v in cols.items():
            self.buf[k].append(v)
        self.n_buf += t.size
        if self.n_buf >= self.rows:
            self._flush()

    def _flush(self, wait: bool = False) -> None:
        import pyarrow as pa

        if self.n_buf:
            arrays = [np.concatenate(self.buf_t)] + [np.concatenate(v) for v in self.buf.values()]
            self.buf_t, self.buf, self.n_buf = [], {k: [] for k in self.buf}, 0
            table = pa.Table.from_arrays([pa.array(a) for a in arrays], schema=self.schema)
            del arrays
            self._wait()
            if self.executor is None or wait:
                self.writer.write_table(table, row_group_size=self.rows)
            else:
                self.inflight = self.executor.submit(self.writer.write_table, table, row_group_size=self.rows)
        if wait:
            self._wait()

    def _wait(self) -> None:
        if self.inflight is not None:
            f, self.inflight = self.inflight, None
            f.result()

    def times(self) -> Iterator[np.ndarray]:
        import pyarrow.parquet as pq

        pf = pq.ParquetFile(self.path)
        for g in range(pf.metadata.num_row_groups):
            yield pf.read_row_group(g, columns=["time_ns"]).column(0).to_numpy()

    def close(self, metadata: dict[bytes, bytes]) -> None:
        self._flush(wait=True)
        self.writer.add_key_value_metadata(metadata)
        self.writer.close()
        self.writer = None

    def abort(self) -> None:
        if self.inflight is not None:
            try:
                self._wait()
            except Exception:   # noqa: BLE001 - the error being raised is the first one
                pass
        if self.writer is not None:
            try:
                self.writer.close()
            except Exception:   # noqa: BLE001 - the temporary folder is removed anyway
                pass


class ChannelCleaner:
    """The store clean-up of one channel, fragment by fragment (see the module docstring).

    Parameters
    ----------
    first : RawChannel, the channel's first fragment (name, kind, unit, column dtypes)
    calibration : rigpipe.rig.Calibration or None (counter range, saturation limits)
    sink : MemorySink or ParquetSink
    window_ns : reorder window (ns); None: unbounded (everything is held until :meth:`finish`)
    source : the input file, for error messages
    """

    def __init__(self, first, calibration, sink, window_ns: int | None = None, source: str = ""):
        self.name, self.kind, self.unit = first.name, first.kind, first.unit
        self.cal = calibration
        self.sink = sink
        self.window = window_ns
        self.source = source
        self.meta = dict(first.meta)
        self.dtypes = {k: np.asarray(v).dtype for k, v in first.columns.items()}
        rng = calibration.counter_range if calibration is not None else None
        self.rng = self.meta.get("counter_range", rng)
        self.unwrap = [k for k in ("tick", "count") if k in self.dtypes] if self.rng is not None else []
        out = {k: (np.dtype(np.int64) if k in self.unwrap else d) for k, d in self.dtypes.items()}
        self.fcols = [k for k, d in out.items() if k != "flags" and d.kind == "f"]
        sat = calibration.saturation if calibration is not None else None
        self.sat = self.meta.get("saturation", sat) if self.fcols else None
        if self.fcols:
            out["flags"] = np.dtype(np.uint8)
        sink.open(out)
        self.n_in = self.n = 0
        self.n_ooo = self.n_same = self.n_dup = 0
        self.fwd = self.bwd = 0
        self.last_arrival: int | None = None
        self.max_seen: int | None = None
        self.pend_t = np.empty(0, np.int64)
        self.pend: dict[str, np.ndarray] = {k: np.empty(0, d) for k, d in self.dtypes.items()}
        self.emitted: int | None = None             # time of the last row passed on
        self.prev: dict[str, Any] | None = None     # that row's values (duplicates)
        self.prev_raw: dict[str, int] = {}          # last raw / unwrapped counter values
        self.prev_unw: dict[str, int] = {}
        self.prev_edge: int | None = None
        self.rep_edges = self.missing_edges = 0
        self.nan = self.satn = 0
        self.t0 = self.t1 = None
        self.blocks: BlockSet | None = None

    # ------------------------------------------------------------------ input
    def add(self, raw) -> None:
        """Take the next fragment of the channel (arrival order)."""
        t = np.asarray(raw.time_ns, dtype=np.int64)
        if set(raw.columns) != set(self.dtypes):
            raise InputError(f"{self.source}: channel {self.name}: columns changed from {sorted(self.dtypes)} "
                             f"to {sorted(raw.columns)}")
        cols = {k: np.asarray(raw.columns[k], dtype=d) for k, d in self.dtypes.items()}
        self.meta.update(raw.meta)
        if raw.blocks is not None:
            if self.blocks is None:
                self.blocks = BlockSet()
            self.blocks.add(raw.blocks)
        if not t.size:
            return
        self.n_in += int(t.size)
        dt = np.diff(t)
        sorted_in = not bool(np.any(dt < 0))
        self.n_ooo += int(np.count_nonzero(dt < 0))
        del dt
        if self.last_arrival is not None and t[0] < self.last_arrival:
            self.n_ooo += 1
        self.last_arrival = int(t[-1])
        tmin = int(t[0]) if sorted_in else int(t.min())
        if self.emitted is not None and tmin < self.emitted:
            back = (self.max_seen - tmin) * 1e-9
            raise InputError(f"{self.source}: channel {self.name}: a sample at {tmin} ns arrives {back:.6g} s behind "
                             f"the latest one, beyond the reorder window of {self.window * 1e-9:g} s (rig "
                             f"[recording] reorder_window_s)")
        tmax = int(t[-1]) if sorted_in else int(t.max())
        self.max_seen = tmax if self.max_seen is None else max(self.max_seen, tmax)
        if self.pend_t.size:
            sorted_in = sorted_in and t[0] >= self.pend_t[-1]
            t = np.concatenate([self.pend_t, t])
            cols = {k: np.concatenate([self.pend[k], v]) for k, v in cols.items()}
        if not sorted_in:
            order = np.argsort(t, kind="stable")
            t = t[order]
            cols = {k: v[order] for k, v in cols.items()}
            del order
        # rows more than the window behind the latest time are final (None: all held until finish)
        cut = 0 if self.window is None else int(np.searchsorted(t, self.max_seen - self.window, "left"))
        self.pend_t = t[cut:]
        self.pend = {k: v[cut:] for k, v in cols.items()}
        if cut:
            self._emit(t[:cut], {k: v[:cut] for k, v in cols.items()})

    # ------------------------------------------------------------------ sorted rows
    def _emit(self, t: np.ndarray, cols: dict[str, np.ndarray]) -> None:
        n = int(t.size)
        # 2. exact duplicates (row i against row i-1; the first against the last row passed on)
        same_t = t[1:] == t[:-1]
        first_same = self.emitted is not None and int(t[0]) == self.emitted
        n_same = int(np.count_nonzero(same_t)) + first_same
        keep = None
        if n_same:
            same_all = same_t.copy()
            for k, v in cols.items():
                eq = v[1:] == v[:-1]
                if v.dtype.kind == "f":
                    eq |= np.isnan(v[1:]) & np.isnan(v[:-1])
                same_all &= eq
            first_dup = first_same and all(_eq(cols[k][0], self.prev[k]) for k in cols)
            n_dup = int(np.count_nonzero(same_all)) + first_dup
            self.n_same += n_same
            self.n_dup += n_dup
            if n_dup:
                keep = np.ones(n, bool)
                keep[1:] = ~same_all
                keep[0] = not first_dup
        self.emitted = int(t[-1])
        self.prev = {k: v[-1] for k, v in cols.items()}
        if keep is not None:
            t = t[keep]
            cols = {k: v[keep] for k, v in cols.items()}
            if not t.size:
                return
        # 3. counter rollover, carried over from the previous row
        for k in self.unwrap:
            v = cols[k]
            if k in self.prev_raw:
                u, c = unwrap_counter(np.concatenate([[self.prev_raw[k]], v]).astype(v.dtype), self.rng,
                                      return_count=True, signed=k == "count")
                u = u[1:] + (self.prev_unw[k] - self.prev_raw[k])
            else:
                u, c = unwrap_counter(v, self.rng, return_count=True, signed=k == "count")
            f, b = c if k == "count" else (c, 0)
            self.fwd += f
            self.bwd += b
            self.prev_raw[k], self.prev_unw[k] = int(v[-1]), int(u[-1])
            cols[k] = u
        # 4. missing edges (the span not covered, counted step by step)
        if "edge_index" in cols:
            ei = cols["edge_index"]
            d = np.diff(ei, prepend=ei[:1] if self.prev_edge is None else [self.prev_edge])
            if self.prev_edge is None:
                d = d[1:]
            self.rep_edges += int(np.count_nonzero(d <= 0))
            self.missing_edges += int(np.sum(d[d > 1] - 1))
            self.prev_edge = int(ei[-1])
        # 5. NaN / saturation flags
        if self.fcols:
            flags = np.zeros(t.size, np.uint8)
            for k in self.fcols:
                v = cols[k]
                flags[np.isnan(v)] |= FLAG_NAN
                if self.sat is not None:
                    flags[(v <= float(self.sat[0])) | (v >= float(self.sat[1]))] |= FLAG_SATURATED
            self.nan += int(np.count_nonzero(flags & FLAG_NAN))
            self.satn += int(np.count_nonzero(flags & FLAG_SATURATED))
            cols["flags"] = flags
        if self.t0 is None:
            self.t0 = int(t[0])
        self.t1 = int(t[-1])
        self.n += int(t.size)
        self.sink.write(t, cols)

    # ------------------------------------------------------------------ end
    def finish(self) -> dict[str, Any]:
        """Pass on what is pending, close the sink, scan for gaps; the channel's summary (counts)."""
        if self.pend_t.size:
            t, cols = self.pend_t, self.pend
            self.pend_t, self.pend = t[:0], {k: v[:0] for k, v in cols.items()}
            self._emit(t, cols)
        meta = self.meta
        if self.rng is not None:
            meta["counter_range"] = int(self.rng)
        if self.sat is not None:
            meta["saturation"] = [float(self.sat[0]), float(self.sat[1])]
        n = self.n
        s: dict[str, Any] = {"kind": self.kind, "unit": self.unit, "samples_in": self.n_in,
                             "out_of_order_fixed": self.n_ooo, "duplicates_removed": self.n_dup,
                             "conflicting_duplicates": self.n_same - self.n_dup,
                             "rollovers_unwrapped": self.fwd + self.bwd, "rollovers_forward": self.fwd,
                             "rollovers_backward": self.bwd, "samples": n, "t_start_ns": self.t0,
                             "t_end_ns": self.t1}
        span = (self.t1 - self.t0) if n > 1 else 0
        s["duration_s"] = span * 1e-9
        s["measured_rate_hz"] = (n - 1) / (span * 1e-9) if span > 0 else None
        nominal = meta.get("nominal_rate_hz")
        s["nominal_rate_hz"] = nominal
        md = {"name": self.name, "kind": self.kind, "unit": self.unit, "meta": meta,
              "calibration": None if self.cal is None else self.cal.as_dict()}
        self.sink.close({b"rigpipe": _dumps(md).encode(), b"unit": self.unit.encode()})
        s["gaps"], s["gaps_first"] = _gaps(self.sink.times, n, nominal) if n > 2 else (0, [])
        if "edge_index" in self.dtypes and n > 1:
            s["missing_edges"] = self.missing_edges
            s["repeated_edge_index"] = self.rep_edges
        if self.blocks is not None:
            s["blocks"] = self.blocks.total
            s["dropped_blocks"] = self.blocks.dropped
            s["repeated_blocks"] = self.blocks.repeated
        s["nan_flagged"] = self.nan
        s["saturated_flagged"] = self.satn
        self.summary = s
        return s

    @property
    def columns(self) -> list[str]:
        return list(self.dtypes) + (["flags"] if self.fcols else [])


def _eq(a, b) -> bool:
    if isinstance(a, (float, np.floating)) and np.isnan(a):
        return bool(np.isnan(b))
    return bool(a == b)


def _steps(times: Iterable[np.ndarray]) -> Iterator[tuple[int, np.ndarray, np.ndarray]]:
    """(index of the first step, start times, steps) of the time steps of a sorted channel, chunk by chunk."""
    prev = None
    pos = 0
    for t in times:
        if not t.size:
            continue
        tt = t if prev is None else np.concatenate([[prev], t])
        d = np.diff(tt)
        yield pos, tt[:-1], d
        pos += d.size
        prev = int(t[-1])


def _gaps(times, n: int, nominal) -> tuple[int, list[list[int]]]:
    """Steps longer than GAP_FACTOR x the period (nominal, else the median of <= ~1e5 evenly spaced
    steps of the whole channel): their count and the first MAX_LISTED_GAPS [start_ns, length_ns]."""
    if nominal:
        period = 1e9 / nominal
    else:
        stride = max(1, (n - 1) // _MEDIAN_STEPS)
        sub = [d[(-pos) % stride::stride].copy() for pos, _, d in _steps(times())]
        period = float(np.median(np.concatenate(sub)))
    if not period > 0:
        return 0, []
    count, first = 0, []
    for _, t, d in _steps(times()):
        big = np.flatnonzero(d > GAP_FACTOR * period)
        count += int(big.size)
        for i in big[:max(0, MAX_LISTED_GAPS - len(first))]:
            first.append([int(t[i]), int(d[i])])
    return count, first
