"""Block-streamed derive of a store: memory bounded by the block, not the record.

Passes (``docs/block-derive.md``):

0. **Scan** (sequential, each channel once or twice, Parquet batches): counts, spans, gaps,
   edge-time offset sums, the typical step, angle checkpoints (speed, speed range) and the
   graduation line sums of :func:`rigpipe.signal.encoder._line_sums`, fed run by run with an
   N-edge overlap (a pure sum: the same as over the whole run).
1. **Blocks**: each contiguous segment's output samples are split into blocks; a block's
   grid is its interior plus the filter start-up ``n_trim`` on each side, on the record's one grid
   lattice ``g0 + k/fs``; its channel rows come from a forward cursor over each channel's file; the
   time-domain chain runs on it (:func:`rigpipe.derive._derive_segment`) and the interior is kept.
   Blocks are independent: they run on :mod:`rigpipe.executor` (waves of a few per worker).
2. **Finish** (sequential): the blocks' rows, in order, get the whole-record offsets (TE mean,
   mesh cycle, axial parts from accumulated bins) and feed the accumulators of
   :mod:`rigpipe.derive.finish`; ``derived.parquet`` is written row group by row group.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from rigpipe.errors import InputError
from rigpipe.signal import encoder as enc
from rigpipe.signal import loa, resample

#: rows per Parquet batch of the scans and cursors (memory: a few batches per channel)
BATCH = 1 << 18
#: an angle checkpoint every this many edges / samples (speed and speed range from the scan)
CHECK_EVERY = 4096


def _pf(store, name):
    import pyarrow.parquet as pq

    return pq.ParquetFile(store.path / store._entry(name)["file"])


def _batches(store, name, columns):
    pf = _pf(store, name)
    have = pf.schema_arrow.names
    cols = [c for c in columns if c in have]
    for b in pf.iter_batches(batch_size=BATCH, columns=cols):
        yield {c: b.column(i).to_numpy(zero_copy_only=False) for i, c in enumerate(cols)}


# --------------------------------------------------------------------------- per-channel preparation
@dataclass
class Prep:
    """How a channel's rows become (time s, value[, residual]) and what the scan found.

    kind: ``edges`` (tick [+ edge_index]), ``position`` (count / angle_rad), ``sampled``."""

    name: str
    kind: str
    columns: list[str]
    n: int = 0
    t_first: float = math.nan
    t_last: float = math.nan
    step: float = 0.0
    gaps: list[tuple[float, float]] = field(default_factory=list)   # (time before, time after)
    checks: list[tuple[float, float]] = field(default_factory=list)  # (time, angle)
    sign: float = 1.0
    # edges
    lines: int = 0
    fc: float = 0.0
    tick0: int = 0
    shift: float = 0.0
    has_index: bool = True
    miss_rows: np.ndarray | None = None        # row after which edges are missing (no edge_index)
    miss_cum: np.ndarray | None = None
    error_rad: np.ndarray | None = None
    # position
    cpr: int = 0
    modulus: int = 0
    # sampled
    gain: float = 1.0
    bias: float = 0.0
    axis: str | None = None
    project: float | None = None
    origin: int = 0
    nominal_hz: float | None = None

    # ------------------------------------------------------------------ rows -> values
    def times(self, a: dict) -> np.ndarray:
        if self.kind == "edges":
            t = (a["tick"] - self.tick0).astype(np.float64)
            t *= 1.0 / self.fc
            t += self.shift
            return t
        return resample.seconds_since(a["time_ns"], self.origin)

    def index(self, a: dict, row0: int) -> np.ndarray:
        if self.has_index:
            return np.asarray(a["edge_index"], dtype=np.int64)
        rows = row0 + np.arange(a["tick"].size, dtype=np.int64)
        k = np.searchsorted(self.miss_rows, rows, side="right")   # gaps before or at this row
        return rows + np.concatenate(([0], self.miss_cum))[k]

    def values(self, a: dict, row0: int, state: dict) -> np.ndarray:
        """Angle (rad, drive direction positive) or calibrated SI value of the rows."""
        if self.kind == "edges":
            j = self.index(a, row0)
            ang = enc.edge_angles(j, self.lines, name=self.name)
            if self.error_rad is not None:
                ang += self.error_rad[j % self.lines]
            return ang
        if self.kind == "position":
            if "angle_rad" in a:
                return self.sign * np.asarray(a["angle_rad"], dtype=np.float64)
            c = np.asarray(a["count"], dtype=np.int64)
            prev = state.get("last")
            seq = c if prev is None else np.concatenate(([prev[0]], c))
            u = _unwrap(seq, self.modulus)
            base = 0 if prev is None else prev[1] - int(u[0])
            u = (u if prev is None else u[1:]) + base
            state["last"] = (int(c[-1]), int(u[-1]))
            return self.sign * u.astype(np.float64) * (2 * np.pi / self.cpr)
        if "value" in a:
            x = loa.calibrate(a["value"], self.gain, self.bias)
        else:
            xyz = np.stack([a["x"], a["y"], a["z"]], axis=1).astype(np.float64)
            x = loa.calibrate(xyz, self.gain, self.bias)
            if self.axis in ("x", "y", "z"):
                x = x[:, "xyz".index(self.axis)]
        if self.project is not None:
            x = x @ loa.LOA_UNIT if x.ndim == 2 else x * self.project
        return x


def _unwrap(c: np.ndarray, modulus: int) -> np.ndarray:
    from rigpipe.counters import unwrap_counter

    return unwrap_counter(c, int(modulus), signed=True)


# --------------------------------------------------------------------------- scan
class LineSums:
    """The graduation line sums of :func:`rigpipe.signal.encoder._line_sums` over edges fed in
    pieces: each contiguous run of ``edge_index`` is summed as over the whole run (a carry of the
    last N edges: the next one-revolution window starts there); runs of at most N + 1 edges are
    left out, as :func:`rigpipe.signal.encoder.estimate_graduation_error` does."""

    def __init__(self, lines: int):
        self.N = int(lines)
        self.acc = np.zeros(self.N)
        self.cnt = np.zeros(self.N)
        self.ct = np.zeros(0)
        self.cj = np.zeros(0, dtype=np.int64)
        self.cont = False                     # the carry continues a run already summed in part

    def _sum(self, t, j):
        s1, c1 = enc._line_sums(t, j, self.N)
        self.acc += s1
        self.cnt += c1

    def feed(self, t: np.ndarray, j: np.ndarray) -> None:
        N = self.N
        tt = np.concatenate((self.ct, t))
        jj = np.concatenate((self.cj, j))
        brk = np.flatnonzero(np.diff(jj) != 1) + 1
        bounds = [0, *brk.tolist(), jj.size]
        for k, (a, b) in enumerate(zip(bounds[:-1], bounds[1:])):
            cont = self.cont and k == 0
            n = b - a
            ok = n > N if cont else n > N + 1
            if b < jj.size:                   # a run closed in this buffer
                if ok:
                    self._sum(tt[a:b], jj[a:b])
                continue
            if ok:                            # the open run: sum its windows, carry the last N edges
                self._sum(tt[a:b], jj[a:b])
                self.ct, self.cj, self.cont = tt[b - N:b].copy(), jj[b - N:b].copy(), True
            else:
                self.ct, self.cj, self.cont = tt[a:b].copy(), jj[a:b].copy(), cont


def scan(store, prep: Prep, *, teeth: int | None = None, chain=None, notes: list | None = None,
         grad: dict | None = None, shaft: str | None = None) -> None:
    """Pass 0 over one channel (module docstring): fills ``prep``."""
    from rigpipe.signal import metrics as met

    n = int(_pf(store, prep.name).metadata.num_rows)
    prep.n = n
    stride = max(1, (n - 1) // 100_000)        # resample.typical_step's subsampling of the steps
    name = prep.name
    if prep.kind == "edges":
        # first scan: the offset of the counter time base to the device clock (the mean offset of
        # encoder.edge_times, in exact integer sums), the typical step, increasing ticks
        s_rel = s_tick = 0
        first = None
        d_sub = []
        last = None
        row = 0
        for a in _batches(store, name, ["time_ns", "tick"]):
            tick = np.asarray(a["tick"], dtype=np.int64)
            if first is None:
                first = (int(tick[0]), int(a["time_ns"][0]) if "time_ns" in a else None)
            seq = tick if last is None else np.concatenate(([last], tick))
            bad = np.flatnonzero(np.diff(seq) <= 0)
            if bad.size:
                i = int(bad[0]) + row - (0 if last is None else 1)
                raise InputError(f"{name}: edge ticks do not increase at edge {i + 1} (tick {int(seq[bad[0]])} "
                                 f"then {int(seq[bad[0] + 1])})")
            s_tick += int(np.sum(tick - first[0]))
            if first[1] is not None:
                s_rel += int(np.sum(np.asarray(a["time_ns"], dtype=np.int64) - first[1]))
            g0 = row - (0 if last is None else 1)                 # global index of the first step here
            d_sub.append(np.diff(seq)[(-g0) % stride::stride].astype(np.float64) / prep.fc)
            last = int(tick[-1])
            row += tick.size
        prep.tick0 = first[0]
        if first[1] is not None:
            prep.shift = (s_rel / n * 1e-9 - s_tick / n / prep.fc) + (first[1] - prep.origin) * 1e-9
        dd = np.concatenate(d_sub)
        prep.step = float(np.median(dd)) if dd.size else 0.0
        if not prep.has_index:
            _scan_missing(store, prep, notes)
        _scan_edges(store, prep, teeth, chain, notes, grad, shaft)
        return
    # position / sampled: one scan
    d_sub, steps, row, last_t = [], [], 0, None
    state: dict = {}
    checks = []
    a_first = a_last = None
    for a in _batches(store, name, prep.columns):
        t = prep.times(a)
        seq = t if last_t is None else np.concatenate(([last_t], t))
        d = np.diff(seq)
        g0 = row - (0 if last_t is None else 1)
        d_sub.append(d[(-g0) % stride::stride])
        v = prep.values(a, row, state)
        met.check_finite(v, name, t)
        if prep.kind == "position":
            checks.extend(zip(t[::CHECK_EVERY].tolist(), v[::CHECK_EVERY].tolist()))
            a_last = (float(t[-1]), float(v[-1]))
            a_first = a_first or (float(t[0]), float(v[0]))
        if last_t is None:
            prep.t_first = float(t[0])
        # gap candidates (the threshold needs the whole record's step): longer than 1.5 × the nominal
        # step, or than 0.75 × this batch's median step (generous; filtered below)
        cand = 1.0 / float(prep.nominal_hz) if prep.nominal_hz else 0.5 * float(np.median(d)) if d.size else 0.0
        big = np.flatnonzero(d > resample.GAP_FACTOR * cand)
        steps.append((seq[:-1][big], d[big]))
        last_t = float(t[-1])
        row += t.size
    prep.t_last = last_t
    dd = np.concatenate(d_sub) if d_sub else np.zeros(0)
    prep.step = 1.0 / float(prep.nominal_hz) if prep.nominal_hz else (float(np.median(dd)) if dd.size else 0.0)
    for tb, d in steps:
        k = np.flatnonzero(d > resample.GAP_FACTOR * prep.step)
        prep.gaps.extend((float(tb[i]), float(tb[i] + d[i])) for i in k)
    if prep.kind == "position":
        checks.append(a_last)
        if a_last[1] < a_first[1]:                                 # counts the other way: drive direction positive
            prep.sign = -1.0
            notes.append(f"{shaft} angle decreases; taken with the opposite sign (drive direction positive)")
            checks = [(t, -v) for t, v in checks]
        prep.checks = checks


def _scan_missing(store, prep: Prep, notes):
    """Edges missing in the gaps of an encoder without ``edge_index``: estimated from the spacing
    (as the whole-record derive did)."""
    rows, miss = [], []
    last, row = None, 0
    for a in _batches(store, prep.name, ["tick"]):
        t = prep.times(a)
        seq = t if last is None else np.concatenate(([last], t))
        d = np.diff(seq)
        m = np.where(d > resample.GAP_FACTOR * prep.step, np.rint(d / prep.step) - 1, 0).astype(np.int64)
        k = np.flatnonzero(m)
        g0 = row - (0 if last is None else 1)                     # step k lies before row g0 + k + 1
        rows.extend((g0 + k + 1).tolist())
        miss.extend(m[k].tolist())
        last = float(t[-1])
        row += t.size
    prep.miss_rows = np.asarray(rows, dtype=np.int64)
    prep.miss_cum = np.cumsum(np.asarray(miss, dtype=np.int64))
    if miss and notes is not None:
        notes.append(f"{prep.name}: no edge_index; {int(sum(miss))} edge(s) missing in {len(miss)} gap(s) estimated "
                     f"from the edge spacing (the angle after a gap is exact only with the edge index)")


def _scan_edges(store, prep: Prep, teeth, chain, notes, grad, shaft):
    """Second scan of an encoder: gaps, angle checkpoints, the graduation line sums."""
    N = prep.lines
    ls = LineSums(N)
    last_t = last_j = None
    j_first = None
    row = 0
    checks = []
    cols = ["tick"] + (["edge_index"] if prep.has_index else [])
    for a in _batches(store, prep.name, cols):
        t = prep.times(a)
        j = prep.index(a, row)
        seq_j = j if last_j is None else np.concatenate(([last_j], j))
        bad = np.flatnonzero(np.diff(seq_j) <= 0)
        if bad.size:
            i = int(bad[0])
            raise InputError(f"{prep.name}: edge_index does not increase at edge {row + i + (0 if last_j is None else 0)} "
                             f"({int(seq_j[i])} then {int(seq_j[i + 1])})")
        if last_t is None:
            prep.t_first = float(t[0])
            j_first = int(j[0])
        seq_t = t if last_t is None else np.concatenate(([last_t], t))
        d = np.diff(seq_t)
        for k in np.flatnonzero(d > resample.GAP_FACTOR * prep.step):
            prep.gaps.append((float(seq_t[k]), float(seq_t[k + 1])))
        ang = enc.edge_angles(j, N, name=prep.name)
        checks.extend(zip(t[::CHECK_EVERY].tolist(), ang[::CHECK_EVERY].tolist()))
        if chain.graduation_correction:
            ls.feed(t, j)
        last_t, last_j = float(t[-1]), int(j[-1])
        row += t.size
    prep.t_last = last_t
    checks.append((last_t, float(last_j * (2 * np.pi / N))))
    prep.checks = checks
    revs = prep.n / max(N, 1)
    if not chain.graduation_correction:
        return
    if revs < chain.graduation_min_revolutions:
        notes.append(f"{prep.name}: graduation correction not applied: {revs:.1f} revolutions recorded, "
                     f"{chain.graduation_min_revolutions} needed for the synchronous average")
        return
    try:
        ex = enc.mesh_exclusion_orders(teeth, N, width=chain.graduation_exclude_width)
        est = enc.graduation_from_sums(ls.acc, ls.cnt, N, exclude_orders=ex, name=prep.name,
                                       missing=int(last_j - j_first) + 1 - prep.n)
    except InputError as exc:
        notes.append(f"{prep.name}: graduation correction not applied: {exc}")
        return
    prep.error_rad = est.error_rad
    grad[shaft] = {**est.summary(), "method": "synchronous average of edge intervals "
                   "(Resor, Trethewey & Maynard 2005), mesh orders k·z and order 1 excluded"}


# --------------------------------------------------------------------------- forward cursor
class Cursor:
    """Rows of one channel by time window, reading its file forward once (windows must not move
    back): ``window(lo, hi, pad)`` -> (t, value) of the rows with lo <= t <= hi plus ``pad`` rows
    on each side. Memory: the rows from the current window on."""

    def __init__(self, store, prep: Prep):
        self.prep = prep
        self.it = _batches(store, prep.name, prep.columns)
        self.t = np.zeros(0)
        self.v = np.zeros(0)
        self.row = 0
        self.state: dict = {}
        self.done = False

    def _more(self, hi: float) -> None:
        ts, vs = [self.t], [self.v]
        last = self.t[-1] if self.t.size else -math.inf
        while last <= hi:
            try:
                a = next(self.it)
            except StopIteration:
                self.done = True
                break
            t = self.prep.times(a)
            v = self.prep.values(a, self.row, self.state)
            self.row += t.size
            ts.append(t)
            vs.append(v)
            last = t[-1]
        if len(ts) > 1:
            self.t = np.concatenate(ts)
            self.v = np.concatenate([x for x in vs if x.size])

    def window(self, lo: float, hi: float, gap: float) -> tuple[np.ndarray, np.ndarray]:
        """The rows with lo <= t <= hi, cut at the first step longer than ``gap`` outside [lo, hi]
        (a block never reaches across a gap into another run)."""
        if not self.done and (self.t.size == 0 or self.t[-1] <= hi):
            self._more(hi)
        a = int(np.searchsorted(self.t, lo, side="left"))
        b = int(np.searchsorted(self.t, hi, side="right"))
        if a > 0:                                   # drop what no later window needs
            self.t, self.v = self.t[a:], self.v[a:]
            b -= a
            a = 0
        t = self.t[:b]
        c = np.searchsorted(t, lo + (hi - lo) * 0.5)
        big = np.flatnonzero(np.diff(t) > gap)
        before = big[big < c]
        after = big[big >= c]
        a = int(before[-1]) + 1 if before.size else 0
        b = int(after[0]) + 1 if after.size else b
        return self.t[a:b], self.v[a:b]
