"""What a store's ``recording.rrd`` holds for a long record, decided before anything is logged.

A one-hour record at full rate cannot be reviewed (nor stored: the bench layout makes ~22 MB of
``.rrd`` per second). So, by default, a record longer than :data:`DEFAULT_WINDOWS` default
windows together gets:

- the **metrics over time** (``trends.parquet``, when derive wrote it);
- a **min/max envelope** of every raw and derived signal over the whole record: per bin of
  :attr:`RrdPlan.envelope_bin_ns` (a 1-2-5 step chosen so the record gives about
  :data:`ENVELOPE_POINTS` bins), the minimum and the maximum of the stored samples in it;
- **full-rate windows**: ``--rrd-window START:END`` (seconds from the recording start,
  repeatable), by default one at the start, the middle and the end of the derived signals'
  span (the filters' edges are not derived), each at most
  :data:`DEFAULT_WINDOW_S` long and short enough that the whole .rrd stays under
  :data:`RRD_TARGET` times the input recording's size (estimated from the store's sample
  counts at :data:`BYTES_PER_POINT` per logged value, the envelope's bins and a fixed share
  per series).

``--rrd full`` keeps every sample (no envelope), and so does a record shorter than the default
windows together. The plan (:meth:`RrdPlan.to_dict`) is recorded in the manifest (``rrd``) and
in the ``.rrd`` (``docs/rrd``).
"""
from __future__ import annotations

import dataclasses
import math

from rigpipe.errors import InputError

MODES = ("default", "full")
#: --help of the options (rigpipe ingest, rigpipe derive)
RRD_HELP = ("What recording.rrd keeps: 'default' (a long record: metrics over time, min/max envelope of "
            "every signal, full rate only in windows) or 'full' (every sample; ~10x the input's size).")
RRD_WINDOW_HELP = ("A window kept at full rate in recording.rrd, START:END in seconds from the recording "
                   "start (e.g. 60:65); repeatable. Default: up to 4 s at the start, middle and end, shorter "
                   "where needed to keep the .rrd under 0.4x the input recording.")
#: length (s) of each default full-rate window, at most
DEFAULT_WINDOW_S = 4.0
#: number of default windows (start, middle, end)
DEFAULT_WINDOWS = 3
#: shortest default window (s) the size budget may give
MIN_WINDOW_S = 0.02
#: the default .rrd of a long record is planned to be at most this share of the input recording's size
RRD_TARGET = 0.4
#: about this many envelope bins over the whole record
ENVELOPE_POINTS = 2000
#: .rrd bytes per logged value at full rate (f64 value + three i64 timelines, before any compression;
#: measured: ~24 on the bench layout)
BYTES_PER_POINT = 32
#: .rrd bytes per envelope point (f64 value + two i64 timelines)
ENVELOPE_BYTES_PER_POINT = 24
#: .rrd bytes of a series' metadata, styling and chunk overheads, and its share of spectra and documents
FIXED_BYTES_PER_SERIES = 20_000


@dataclasses.dataclass(frozen=True)
class RrdPlan:
    """``mode`` "full" (every sample) or "windows" (envelope + full-rate ``windows_ns``, ns since
    the origin, [start, stop)); ``requested``: the options as given (None: the defaults)."""
    mode: str
    duration_ns: int
    windows_ns: tuple[tuple[int, int], ...] = ()
    envelope_bin_ns: int | None = None
    reason: str = ""
    requested: dict | None = None

    @property
    def full(self) -> bool:
        return self.mode == "full"

    def to_dict(self) -> dict:
        return {"mode": self.mode, "duration_s": self.duration_ns / 1e9,
                "windows_s": [[a / 1e9, b / 1e9] for a, b in self.windows_ns],
                "envelope_bin_s": None if self.envelope_bin_ns is None else self.envelope_bin_ns / 1e9,
                "reason": self.reason, "requested": self.requested}

    def markdown(self) -> str:
        if self.full:
            return f"# Recording contents\n\nEvery stored sample at full rate ({self.reason}).\n"
        w = ", ".join(f"{a * 1e-9:.3f}–{b * 1e-9:.3f} s" for a, b in self.windows_ns)
        return ("# Recording contents\n\n"
                f"- record: {self.duration_ns * 1e-9:.3f} s; {self.reason}\n"
                f"- full-rate windows (s from the start): {w}\n"
                f"- min/max envelope of every signal in bins of {self.envelope_bin_ns * 1e-9:g} s: "
                "`<signal>/min`, `<signal>/max` (every extreme of the record survives)\n"
                "- metrics over time: `trends/...` (when derived)\n\n"
                "Other windows: `rigpipe ingest RUN --rrd-window START:END` (repeatable); "
                "everything: `--rrd full`.\n")


def parse_window(text: str) -> tuple[float, float]:
    """``"START:END"`` (seconds from the recording start) -> (start, end); InputError naming the value."""
    s = str(text).strip()
    parts = s.split(":")
    try:
        if len(parts) != 2:
            raise ValueError
        a, b = float(parts[0]), float(parts[1])
    except ValueError:
        raise InputError(f"--rrd-window {text!r}: expected START:END in seconds from the recording start, "
                         f"e.g. 60:65") from None
    if not (math.isfinite(a) and math.isfinite(b)):
        raise InputError(f"--rrd-window {text!r}: START and END must be finite seconds")
    if a < 0:
        raise InputError(f"--rrd-window {text!r}: START {a:g} s is before the recording start (0 s)")
    if b <= a:
        raise InputError(f"--rrd-window {text!r}: END {b:g} s must be after START {a:g} s")
    return a, b


def check_options(mode: str | None, windows) -> None:
    """The checks that need no store (CLI, before any work): mode known, windows well formed."""
    if mode is not None and mode not in MODES:
        raise InputError(f"--rrd {mode!r}: must be one of {', '.join(MODES)}")
    if mode == "full" and windows:
        raise InputError(f"--rrd-window {windows[0]!r}: not with --rrd full (which keeps every sample)")
    for w in windows or ():
        parse_window(w)


def nice_step_ns(span_ns: float) -> int:
    """The smallest 1-2-5 x 10^k ns step >= ``span_ns`` (>= 1 ns)."""
    if span_ns <= 1:
        return 1
    e = 10 ** math.floor(math.log10(span_ns))
    for m in (1, 2, 5, 10):
        if m * e >= span_ns:
            return int(m * e)
    return int(10 * e)  # pragma: no cover


def record_span_ns(store) -> int:
    """The record's duration: the last stored device time of any channel minus the origin (ns)."""
    origin = store.time_origin_ns
    ends = [int(e["t_end_ns"]) for e in store.manifest.get("channels", {}).values() if e.get("t_end_ns") is not None]
    return max(max(ends, default=origin) - origin, 0)


def full_rate_points(store) -> tuple[int, int]:
    """(values logged at full rate, number of series) of the whole record: raw value columns
    (encoders: one edge interval per edge) and derived signals, from the sample counts."""
    import pyarrow.parquet as pq

    from rigpipe.viz.rerun_log import group_of, raw_value_columns

    n = series = 0
    for name, e in store.manifest.get("channels", {}).items():
        k = len(raw_value_columns(e.get("columns") or []))
        n += int(e.get("samples") or 0) * k
        series += k
    d = store.file("derived.parquet")
    if d.exists():
        md = pq.ParquetFile(d).metadata
        k = sum(1 for i in range(md.num_columns) if group_of(md.schema.column(i).name) is not None)
        n += md.num_rows * k
        series += k
    return n, series


def derived_span_ns(store) -> tuple[int, int] | None:
    """(first, last) derived grid time, ns since the origin, from derived.parquet's ``time_s``
    (its statistics, else the first and the last row group's ``time_s`` read batch by batch);
    None without derived signals."""
    import pyarrow.parquet as pq

    d = store.file("derived.parquet")
    if not d.exists():
        return None
    pf = pq.ParquetFile(d)
    md = pf.metadata
    if "time_s" not in pf.schema_arrow.names or md.num_rows == 0:
        return None
    ti = pf.schema_arrow.names.index("time_s")
    stats = [md.row_group(g).column(ti).statistics for g in range(md.num_row_groups)]
    if all(st is not None and st.has_min_max for st in stats):
        lo, hi = min(float(st.min) for st in stats), max(float(st.max) for st in stats)
    else:
        first = next(pf.iter_batches(batch_size=1, row_groups=[0], columns=["time_s"]))
        lo = float(first.column(0)[0].as_py())
        hi = -math.inf
        for b in pf.iter_batches(batch_size=1 << 18, row_groups=[md.num_row_groups - 1], columns=["time_s"]):
            if b.num_rows:
                hi = float(b.column(0)[b.num_rows - 1].as_py())
    return int(round(lo * 1e9)), int(round(hi * 1e9))


def plan(store, mode: str | None = None, windows=None) -> RrdPlan:
    """The plan for ``store`` from the options (``mode`` None = "default"; ``windows``:
    ``"START:END"`` strings); InputError (one line, naming the value) for a bad option."""
    check_options(mode, windows)
    requested = None if mode is None and not windows else {"mode": mode or "default", "windows": list(windows or [])}
    dur = record_span_ns(store)
    if mode == "full":
        return RrdPlan("full", dur, reason="--rrd full", requested=requested)
    bin_ns = nice_step_ns(max(dur, 1) / ENVELOPE_POINTS)
    if windows:
        ws = []
        for w in windows:
            a, b = parse_window(w)
            if a * 1e9 >= dur:
                raise InputError(f"--rrd-window {w!r}: START {a:g} s is after the recording's end "
                                 f"({dur * 1e-9:.3f} s)")
            if b * 1e9 > dur + 1e9:     # a window may end up to 1 s past the last sample (rounding of END)
                raise InputError(f"--rrd-window {w!r}: END {b:g} s is past the recording's end "
                                 f"({dur * 1e-9:.3f} s)")
            ws.append((int(round(a * 1e9)), int(round(b * 1e9))))
        return RrdPlan("windows", dur, _merge(ws), bin_ns, "windows chosen with --rrd-window", requested)
    if dur <= DEFAULT_WINDOWS * DEFAULT_WINDOW_S * 1e9:
        return RrdPlan("full", dur, reason=f"a record of {dur * 1e-9:.3f} s, shorter than the "
                       f"{DEFAULT_WINDOWS} default windows of {DEFAULT_WINDOW_S:g} s together", requested=requested)
    length = DEFAULT_WINDOW_S
    why = f"default windows of {DEFAULT_WINDOW_S:g} s"
    size = int((store.manifest.get("input") or {}).get("size_bytes") or 0)
    points, series = full_rate_points(store)
    if size > 0 and points > 0:
        per_s = points * BYTES_PER_POINT / (dur * 1e-9)
        fixed = series * ((dur // bin_ns + 2) * 2 * ENVELOPE_BYTES_PER_POINT + FIXED_BYTES_PER_SERIES)
        fit = max(RRD_TARGET * size - fixed, 0.0) / per_s / DEFAULT_WINDOWS
        if fit < length:
            length = max(fit, MIN_WINDOW_S)
            why = (f"default windows of {length:.3g} s (so that the .rrd stays under {RRD_TARGET:g} x "
                   f"the input's {size / 1e6:.1f} MB)")
    L = int(round(length * 1e9))
    lo, hi = derived_span_ns(store) or (0, dur)       # where the derived signals are (after the filters' edges)
    if hi - lo < DEFAULT_WINDOWS * L:
        lo, hi = 0, dur
    mid = (lo + hi) // 2
    ws = [(lo, lo + L), (mid - L // 2, mid - L // 2 + L), (hi + 1 - L, hi + 1)]
    return RrdPlan("windows", dur, _merge(ws), bin_ns, why, requested)


def _merge(ws: list[tuple[int, int]]) -> tuple[tuple[int, int], ...]:
    out: list[list[int]] = []
    for a, b in sorted(ws):
        if out and a <= out[-1][1]:
            out[-1][1] = max(out[-1][1], b)
        else:
            out.append([a, b])
    return tuple((a, b) for a, b in out)


def needs_rewrite(store, mode: str | None, windows) -> bool:
    """Whether an existing ``recording.rrd`` was written with other explicit options than these
    (no options given: keep whatever was written)."""
    if mode is None and not windows:
        return False
    want = {"mode": mode or "default", "windows": list(windows or [])}
    return ((store.manifest.get("rrd") or {}).get("requested")) != want
