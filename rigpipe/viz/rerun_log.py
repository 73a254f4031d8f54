"""Rerun recording of a derived store: ``<store>/recording.rrd``.

Entity layout::

    raw/<channel>/<column>            raw sampled channels (recorded units); encoders as the
                                      edge interval (µs) at each edge
    encoders/<shaft>_speed_rpm, encoders/te_m
    loa/loa_acceleration_m_s2
    accelerometers/<name>_m_s2
    axial/axial_displacement_m, axial_short_m, axial_long_m, axial_acceleration_m_s2
    scalars/<unit>/<name>             temperature / scalar sensors, calibrated (degC, Pa, ...)
    <any signal above>/min, /max      a long record: min/max envelope per bin (time + timestamp only)
    trends/<group>/<column>           metrics over time from trends.parquet (speed, sensors, rms, harmonics)
    spectra/<signal>                  BarChart of the amplitude spectrum (abscissa Hz, to 1.5 x cut-off)
    harmonics/<signal>                BarChart of mesh-harmonic amplitudes (abscissa: harmonic number)
    docs/rig, docs/metrics, docs/rrd  TextDocument (markdown); docs/rrd: what the file holds (the plan)

What is at full rate is decided first (:mod:`rigpipe.viz.rrd_plan`): every sample for a short
record or ``--rrd full``; otherwise full-rate windows plus the envelope of the whole record.
Every file is read from the store in batches (:data:`BATCH_ROWS`), never whole, and the SDK's
queue is drained after each batch, so memory does not grow with the record's length.

Time series are on three timelines: ``time``, the duration since the recording's start
(``timedelta64[ns]``; the store's int64 ``time_origin_ns``, its first device time),
``timestamp``, the absolute device time (``datetime64[ns]``, origin + duration, both
int64, so no float epoch seconds ever), and ``sample`` (sample index within the
channel). Raw channels keep their exact int64 device times; derived signals are on the
uniform grid (``time_s`` relative to the origin, rounded to the ns). The recording's
start time (``RecordingInfo``) is the recording's start, not the time of writing. Every series goes through ``rr.send_columns``; the blueprint
lays out: encoders and TE, LOA acceleration, accelerometers, axial displacement,
spectra, and the two documents.
"""
from __future__ import annotations

import json
import math
import os
from pathlib import Path

import numpy as np

from rigpipe.viz.runup_plots import log_runup


GROUPS = {"encoders": "encoders and TE", "loa": "LOA acceleration", "accelerometers": "accelerometers",
          "axial": "axial displacement", "scalars": "temperatures and scalars"}
MAX_BARS = 800
TREND_LABELS = {"trends/speed": "speeds", "trends/sensors": "sensor means", "trends/rms": "RMS",
                "trends/harmonics": "mesh harmonics", "trends/other": "metrics"}


def _group(name: str) -> str | None:
    if name.endswith("_speed_rpm") or name == "te_m":
        return "encoders"
    if name == "loa_acceleration_m_s2":
        return "loa"
    if name.startswith("axial_"):
        return "axial"
    if name.endswith("_m_s2") and not name.endswith("angular_acceleration_rad_s2"):
        return "accelerometers"
    return None


def send_series(rec, path: str, t_s: np.ndarray | None, y: np.ndarray, *, t0: float = 0.0,
                origin_ns: int | None = None, rel_ns: np.ndarray | None = None, sample: bool = True,
                first_sample: int = 0, samples: np.ndarray | None = None) -> None:
    """One scalar series via ``rr.send_columns`` on the ``time`` (duration, ns) and ``sample``
    timelines, and on ``timestamp`` (absolute, ``origin_ns`` + duration) when ``origin_ns`` is given.

    ``rel_ns`` (int64 ns since the origin) is used as is; otherwise ``t_s`` (float s since the
    origin, minus ``t0``) is rounded to the ns. The ``sample`` timeline counts from
    ``first_sample`` (or is ``samples``); ``sample=False`` leaves it out (envelopes, whose points
    are no samples)."""
    import rerun as rr

    if rel_ns is not None:
        d = np.asarray(rel_ns, dtype=np.int64)
    else:
        d = np.round((np.asarray(t_s, dtype=np.float64) - t0) * 1e9).astype(np.int64)
    idx = [rr.TimeColumn("time", duration=d.astype("timedelta64[ns]"))]
    if origin_ns is not None:
        idx.append(rr.TimeColumn("timestamp", timestamp=(d + np.int64(origin_ns)).astype("datetime64[ns]")))
    if sample:
        seq = (np.asarray(samples, dtype=np.int64) if samples is not None
               else np.arange(first_sample, first_sample + d.size, dtype=np.int64))
        idx.append(rr.TimeColumn("sample", sequence=seq))
    rr.send_columns(path, indexes=idx, columns=rr.Scalars.columns(scalars=np.asarray(y, dtype=np.float64)),
                    recording=rec)


def blueprint(present: set[str]):
    """Views for review: encoders and TE, LOA acceleration, accelerometers, axial displacement, spectra."""
    import rerun.blueprint as rrb

    ts = [rrb.TimeSeriesView(origin=g, name=label) for g, label in GROUPS.items() if g in present]
    trends = [rrb.TimeSeriesView(origin=p, name=f"{TREND_LABELS.get(p, p)} over time")
              for p in sorted(present) if p.startswith("trends/")]
    if trends:
        ts = [rrb.Tabs(rrb.Vertical(*ts, name="signals") if ts else rrb.Spatial2DView(origin="none", name="signals"),
                       rrb.Vertical(*trends, name="metrics over time"))]
    right = [rrb.BarChartView(origin=p, name=p.split("/", 1)[1]) for p in sorted(present) if p.startswith("spectra/")]
    right = right[:4]
    docs = rrb.Vertical(rrb.TextDocumentView(origin="docs/metrics", name="metrics"),
                        rrb.TextDocumentView(origin="docs/rrd", name="contents"),
                        rrb.TextDocumentView(origin="docs/rig", name="rig"))
    if "runup" in present:
        ts.append(rrb.TimeSeriesView(origin="runup", name="order cuts (timeline speed_rpm: amplitude against speed)"))
    raw = rrb.TimeSeriesView(origin="raw", name="raw channels")
    main = rrb.Horizontal(rrb.Vertical(*ts, raw) if ts else raw,
                          rrb.Vertical(*right) if right else rrb.Spatial2DView(origin="none", name="no spectra"),
                          docs, column_shares=[3, 2, 1.3])
    return rrb.Blueprint(main, collapse_panels=True)


def _num(v, spec: str) -> str:
    """A metric as text; metrics.json holds null for a value that is not finite (shown as nan)."""
    return format(float("nan") if v is None else float(v), spec)


def metrics_markdown(metrics: dict) -> str:
    """Headline metrics as markdown."""
    lines = ["# Derived metrics", "",
             f"mesh frequency {metrics.get('mesh_frequency_hz', float('nan')):.2f} Hz, "
             f"grid {metrics.get('grid_rate_hz', 0):.0f} Hz, cut-off {metrics.get('cutoff_hz', 0):.1f} Hz, "
             f"stationary: {metrics.get('stationary')}", "",
             "| signal | mean | RMS (about the mean) | p-p | kurtosis | crest | noise floor | SNR dB |",
             "|---|---|---|---|---|---|---|---|"]
    for name, m in metrics.get("signals", {}).items():
        nf = m.get("noise_floor") or {}
        floor = max([v for v in nf.values() if v is not None], default=None)
        lines.append(f"| {name} | {_num(m.get('mean'), '.4g')} | {_num(m.get('rms'), '.4g')} | "
                     f"{_num(m.get('peak_to_peak'), '.4g')} | {_num(m.get('kurtosis'), '.3f')} | "
                     f"{_num(m.get('crest_factor'), '.3f')} | {_num(floor, '.3g')} | {_num(m.get('snr_db'), '.1f')} |")
    gaps = metrics.get("gaps") or {}
    if gaps.get("count"):
        from rigpipe.derive import gap_line

        lines += ["", "## Gaps", "", gap_line(gaps)]
    sc = metrics.get("scalars") or {}
    if sc:   # temperature / scalar sensors (rigpipe.signal.scalars)
        from rigpipe.signal.scalars import format_line

        lines += ["", "## Temperatures and scalars (mean, min–max)", ""] + [f"- {format_line(k, v)}" for k, v in sc.items()]
    nd = metrics.get("not_derived") or {}
    if nd:
        lines += ["", "## Not derived", ""] + [f"- **{k}**: {v}" for k, v in nd.items()]
    notes = metrics.get("notes") or []
    if notes:
        lines += ["", "## Notes", ""] + [f"- {n}" for n in notes]
    return "\n".join(lines) + "\n"


#: rows per batch read from a channel or derived.parquet (bounded memory: ~2 MB per column)
BATCH_ROWS = 1 << 18
#: grey of the envelope lines (min and max of a signal)
ENVELOPE_RGB = (140, 140, 140)


def raw_value_columns(columns) -> list[str]:
    """The columns of a stored channel logged as raw series (encoders: the edge interval from ``tick``)."""
    cols = list(columns)
    if "tick" in cols:
        return ["tick"]
    return [c for c in cols if c not in ("time_ns", "flags", "edge_index")]


group_of = _group


class Envelope:
    """Streaming min/max per bin of ``bin_ns`` (bin k: ``k*bin_ns <= rel_ns < (k+1)*bin_ns``,
    ns since the origin): :meth:`add` batches in any order (sorted ones take the fast path);
    memory is two floats per bin. Non-finite samples are left out (an all-NaN bin has no point)."""

    def __init__(self, bin_ns: int, duration_ns: int):
        self.bin_ns = int(bin_ns)
        self.n = int(duration_ns) // self.bin_ns + 2
        self.mn = np.full(self.n, np.inf)
        self.mx = np.full(self.n, -np.inf)

    def add(self, rel_ns: np.ndarray, y: np.ndarray) -> None:
        y = np.asarray(y, dtype=np.float64)
        b = np.asarray(rel_ns, dtype=np.int64) // self.bin_ns
        ok = np.isfinite(y) & (b >= 0) & (b < self.n)
        if not ok.all():
            b, y = b[ok], y[ok]
        if b.size == 0:
            return
        if b.size == 1 or bool(np.all(b[1:] >= b[:-1])):
            starts = np.flatnonzero(np.r_[True, b[1:] != b[:-1]])
            k = b[starts]
            self.mn[k] = np.minimum(self.mn[k], np.minimum.reduceat(y, starts))
            self.mx[k] = np.maximum(self.mx[k], np.maximum.reduceat(y, starts))
        else:
            np.minimum.at(self.mn, b, y)
            np.maximum.at(self.mx, b, y)

    def send(self, rec, path: str, origin_ns: int) -> None:
        """``<path>/min`` and ``<path>/max`` at the bins' centres (grey lines)."""
        import rerun as rr

        k = np.flatnonzero(np.isfinite(self.mn))
        if k.size == 0:
            return
        t = k * np.int64(self.bin_ns) + np.int64(self.bin_ns // 2)
        for side, v in (("min", self.mn[k]), ("max", self.mx[k])):
            rr.log(f"{path}/{side}", rr.SeriesLines(colors=[ENVELOPE_RGB], names=[f"{path.rsplit('/', 1)[-1]} {side}"]),
                   static=True, recording=rec)
            send_series(rec, f"{path}/{side}", None, v, origin_ns=origin_ns, rel_ns=t, sample=False)


class _Series:
    """One logged signal: its envelope (plan with windows) and its full-rate windows, batch by batch.
    ``sample`` is the running index of the signal's values (the ``sample`` timeline)."""

    def __init__(self, rec, path: str, plan, origin_ns: int):
        self.rec, self.path, self.plan, self.origin = rec, path, plan, origin_ns
        self.env = None if plan.full else Envelope(plan.envelope_bin_ns, plan.duration_ns)
        self.sample = 0

    def add(self, rel_ns: np.ndarray, y: np.ndarray) -> None:
        n = rel_ns.size
        if n == 0:
            return
        idx0 = self.sample
        self.sample += n
        if self.plan.full:
            send_series(self.rec, self.path, None, y, origin_ns=self.origin, rel_ns=rel_ns, first_sample=idx0)
            return
        self.env.add(rel_ns, y)
        srt = n == 1 or bool(rel_ns[-1] >= rel_ns[0] and np.all(rel_ns[1:] >= rel_ns[:-1]))
        for a, b in self.plan.windows_ns:
            if srt:
                i, j = np.searchsorted(rel_ns, [a, b], side="left")
                if j > i:
                    send_series(self.rec, self.path, None, y[i:j], origin_ns=self.origin, rel_ns=rel_ns[i:j],
                                first_sample=idx0 + int(i))
            else:
                k = np.flatnonzero((rel_ns >= a) & (rel_ns < b))
                if k.size:
                    send_series(self.rec, self.path, None, y[k], origin_ns=self.origin, rel_ns=rel_ns[k],
                                samples=idx0 + k)

    def finish(self) -> None:
        if self.env is not None:
            self.env.send(self.rec, self.path, self.origin)


def _drain(rec) -> None:
    """Wait until the SDK has written what was sent (its queue is unbounded: at full rate it
    would otherwise hold gigabytes while the file sink catches up)."""
    rec.flush(timeout_sec=FLUSH_TIMEOUT_S)


def log_raw(rec, store, plan, origin: int) -> None:
    """Every stored channel's value columns (encoders: the edge interval in µs at each edge, from
    consecutive unwrapped ticks), read row group by row group."""
    import pyarrow.parquet as pq

    for name, e in store.manifest.get("channels", {}).items():
        if not int(e.get("samples") or 0):
            continue
        pf = pq.ParquetFile(store.path / e["file"])
        cols = raw_value_columns(pf.schema_arrow.names)
        types = {f.name: f.type for f in pf.schema_arrow}
        cols = [c for c in cols if getattr(types[c], "bit_width", None) and not str(types[c]).startswith(("bool",
                                                                                                        "timestamp"))]
        if not cols:
            continue
        enc = cols == ["tick"]
        if enc:
            fc = float((e.get("meta") or {}).get("counter_clock_hz") or 1.0)
            series = {"tick": _Series(rec, f"raw/{name}/edge_interval_us", plan, origin)}
            last = None
        else:
            series = {c: _Series(rec, f"raw/{name}/{c}", plan, origin) for c in cols}
        for batch in pf.iter_batches(batch_size=BATCH_ROWS, columns=["time_ns"] + cols):
            rel = batch.column(0).to_numpy().astype(np.int64) - np.int64(origin)     # exact int64
            if enc:
                tick = batch.column(1).to_numpy().astype(np.int64)
                if last is None:
                    iv, rel = np.diff(tick) / fc * 1e6, rel[1:]
                else:
                    iv = np.diff(tick, prepend=last) / fc * 1e6
                last = tick[-1] if tick.size else last
                series["tick"].add(rel, iv)
            else:
                for i, c in enumerate(cols, start=1):
                    series[c].add(rel, batch.column(i).to_numpy(zero_copy_only=False).astype(np.float64, copy=False))
            _drain(rec)
        for s in series.values():
            s.finish()


def log_derived(rec, store, plan, origin: int) -> set[str]:
    """The derived signals of ``derived.parquet`` (uniform grid, ``time_s`` since the origin rounded
    to the ns), batch by batch; the groups present."""
    import pyarrow.parquet as pq

    pf = pq.ParquetFile(store.file("derived.parquet"))
    names = [c for c in pf.schema_arrow.names if _group(c) is not None]
    if not names or "time_s" not in pf.schema_arrow.names:
        return set()
    series = {c: _Series(rec, f"{_group(c)}/{c}", plan, origin) for c in names}
    for batch in pf.iter_batches(batch_size=BATCH_ROWS, columns=["time_s"] + names):
        rel = np.round(batch.column(0).to_numpy() * 1e9).astype(np.int64)
        for i, c in enumerate(names, start=1):
            series[c].add(rel, batch.column(i).to_numpy(zero_copy_only=False).astype(np.float64, copy=False))
        _drain(rec)
    for s in series.values():
        s.finish()
    return {_group(c) for c in names}


#: trends.parquet column -> its group under ``trends/`` (checked in order)
TREND_GROUPS = (("speed", lambda c: c.endswith("_speed_rpm")), ("sensors", lambda c: c.endswith("_mean")),
                ("rms", lambda c: c.endswith("_rms")),
                ("harmonics", lambda c: c.rsplit("_", 1)[-1][:1] == "h" and c.rsplit("_", 1)[-1][1:].isdigit()))


def log_trends(rec, store, origin: int) -> set[str]:
    """The metrics over time (``trends.parquet``: one row per analysis interval, ``time_s`` its centre
    since the origin) as ``trends/<group>/<column>``; nothing when the store has none."""
    import pyarrow.parquet as pq

    p = store.file("trends.parquet")
    if not p.exists():
        return set()
    tab = pq.read_table(p)
    if "time_s" not in tab.column_names or tab.num_rows == 0:
        return set()
    rel = np.round(tab.column("time_s").to_numpy() * 1e9).astype(np.int64)
    present = set()
    for c in tab.column_names:
        if c in ("t_start_s", "t_end_s", "time_s"):
            continue
        g = next((g for g, f in TREND_GROUPS if f(c)), "other")
        v = tab.column(c).to_numpy(zero_copy_only=False).astype(np.float64)
        ok = np.isfinite(v)
        if ok.any():
            send_series(rec, f"trends/{g}/{c}", None, v[ok], origin_ns=origin, rel_ns=rel[ok])
            present.add(f"trends/{g}")
    return present


def log_store(rec, store, result=None, plan=None) -> set[str]:
    """Send the raw channels, derived signals, trends, spectra and documents of a store to ``rec``,
    reading every file from the store in bounded memory (``result`` is accepted for old callers
    and not used); ``plan`` (:func:`rigpipe.viz.rrd_plan.plan`, default: the store's default plan)
    says what goes at full rate."""
    import pyarrow.parquet as pq
    import rerun as rr

    from rigpipe.viz import rrd_plan

    plan = plan or rrd_plan.plan(store)
    present: set[str] = set()
    metrics = json.loads(store.file("metrics.json").read_text())
    origin = int(metrics.get("time_origin_ns", store.time_origin_ns))
    rec.send_recording_start_time_nanos(origin)
    log_raw(rec, store, plan, origin)
    present.add("raw")
    if log_scalars(rec, store, origin):
        present.add("scalars")
    present |= log_derived(rec, store, plan, origin)
    present |= log_trends(rec, store, origin)
    spec = pq.read_table(store.file("spectra.parquet"), filters=[("kind", "==", "amplitude")]).to_pandas()
    cutoff = float(metrics.get("cutoff_hz") or np.inf)
    for name, grp in spec.groupby("signal", observed=True):
        f = grp["x"].to_numpy()
        a = grp["value"].to_numpy()
        keep = f <= 1.5 * cutoff
        f, a = f[keep], a[keep]
        k = max(int(math.ceil(f.size / MAX_BARS)), 1)
        m = (f.size // k) * k
        if m == 0:
            continue
        fb, ab = f[:m].reshape(-1, k).mean(axis=1), a[:m].reshape(-1, k).max(axis=1)
        w = float(fb[1] - fb[0]) if fb.size > 1 else 1.0
        rr.log(f"spectra/{name}", rr.BarChart(ab, abscissa=fb, widths=np.full(fb.size, w, np.float32)),
               static=True, recording=rec)
        present.add(f"spectra/{name}")
    for name, m in metrics.get("signals", {}).items():
        h = [r for r in m.get("harmonics", []) if r["shaft"] == "" and r["amplitude"] is not None]
        if h:
            rr.log(f"harmonics/{name}", rr.BarChart(np.array([r["amplitude"] for r in h], dtype=np.float64),
                                                    abscissa=np.array([r["harmonic"] for r in h], dtype=np.float64)),
                   static=True, recording=rec)
    rig_text = store.manifest.get("rig", {}).get("text", "")
    rr.log("docs/rig", rr.TextDocument(f"# Rig description\n\n```toml\n{rig_text}\n```\n",
                                       media_type=rr.MediaType.MARKDOWN), static=True, recording=rec)
    rr.log("docs/metrics", rr.TextDocument(metrics_markdown(metrics), media_type=rr.MediaType.MARKDOWN),
           static=True, recording=rec)
    rr.log("docs/rrd", rr.TextDocument(plan.markdown(), media_type=rr.MediaType.MARKDOWN), static=True, recording=rec)
    return present


# ---------------------------------------------------------------------------- temperatures and scalars
def log_scalars(rec, store, origin_ns: int) -> bool:
    """Temperature / scalar sensors, calibrated (:mod:`rigpipe.signal.scalars`), as
    ``scalars/<unit>/<name>`` (one view per unit: temperatures in °C together), on the same
    timelines as the raw channels (int64 ns relative to ``origin_ns``, the recording start).
    Unusable samples (flagged, non-finite) are left out."""
    from rigpipe.signal.scalars import calibrated, scalar_sensors

    present = set(store.channel_names)
    sent = False
    for s in scalar_sensors(store.rig):
        if s.name not in present:
            continue
        t_ns, v, ok, unit = calibrated(store, s)
        if not ok.any():
            continue
        u = unit.replace("/", "_") or "1"
        send_series(rec, f"scalars/{u}/{s.name}", None, v[ok], origin_ns=origin_ns,
                    rel_ns=np.asarray(t_ns[ok], dtype=np.int64) - np.int64(origin_ns))
        sent = True
    return sent


def write_recording(store_path, result=None, path=None, *, spawn: bool = False,
                    application_id: str = "rigpipe", rrd: str | None = None, windows=None) -> Path:
    """Write ``<store>/recording.rrd`` (atomically) from a derived store; ``spawn`` opens the viewer.

    Everything is read from the store's files in bounded memory (``result``, a
    :class:`rigpipe.derive.DeriveResult` or None, only ties the stage to the derive it came from).
    ``rrd`` ("default" | "full", None: default) and ``windows`` (``"START:END"`` strings, s from
    the recording start) choose what is at full rate (:func:`rigpipe.viz.rrd_plan.plan`); a bad
    value is an InputError before anything is written. The plan is recorded in the manifest
    (``rrd``) and in the .rrd (``docs/rrd``).
    The store's own recording.rrd is its ``rrd`` stage (:meth:`rigpipe.store.Store.writing_stage`:
    under the store's lock, recorded last in the manifest); a write error (full disk) is an
    InputError naming the path and the space, and nothing is left behind (see :func:`_save_rrd`).
    """
    from rigpipe.fsutil import output_errors
    from rigpipe.store import Store
    from rigpipe.viz import rrd_plan

    st = Store.open(store_path)
    if not st.file("derived.parquet").exists():
        from rigpipe.errors import InputError

        raise InputError(f"{store_path}: no derived.parquet; run `rigpipe derive` first")
    plan = rrd_plan.plan(st, rrd, windows)
    out = Path(path) if path is not None else st.file("recording.rrd")

    def log(rec):
        rec.send_recording_name(st.path.stem)
        present = log_store(rec, st, plan=plan)
        if log_runup(rec, st):               # a run-up: order cuts against speed
            present.add("runup")
        rec.send_blueprint(blueprint(present))

    if out.resolve() == st.file("recording.rrd").resolve():
        from rigpipe.store import stage_hash

        made = None if result is None else stage_hash([st.stage("store").get("hash"), result.chain.to_dict()])
        with st.writing_stage("rrd", [application_id, plan.to_dict()], after=made) as entries:
            _save_rrd(out, application_id, log)
            entries["rrd"] = plan.to_dict()
    else:
        with output_errors(out):
            _save_rrd(out, application_id, log)
    if spawn:
        spawn_viewer(out)
    return out


#: Bound (s) of the wait for the Rerun SDK to hand over the last bytes once everything is logged.
FLUSH_TIMEOUT_S = 300.0


def _save_rrd(out: Path, application_id: str, log) -> None:
    """Run ``log(rec)`` on a recording stream saved to ``out`` atomically, with every write checked.

    The SDK's file sink logs a write error (``No space left on device``) and stops its
    writer thread, after which the process could wait forever. So the SDK writes into a FIFO
    and this process copies it to the temporary file, checking each write: on an error the
    copy goes on reading (and discarding) so the SDK never blocks, and the error is raised
    once logging ends; the flush is bounded (:data:`FLUSH_TIMEOUT_S`). Without FIFOs (not
    POSIX) the SDK writes the file itself.
    """
    import threading

    import rerun as rr

    from rigpipe.fsutil import atomic_path, test_kill_point

    with atomic_path(out) as tmp:
        # no automatic properties: they stamp the time of writing as the recording's start time;
        # log_store sends the recording's own start (its first device time) instead
        rec = rr.RecordingStream(application_id, send_properties=False)
        if not hasattr(os, "mkfifo"):  # pragma: no cover
            rec.save(str(tmp))
            log(rec)
            rec.flush(timeout_sec=FLUSH_TIMEOUT_S)
            rec.disconnect()
            return
        fifo = tmp.with_name(tmp.name + ".fifo")
        os.mkfifo(fifo)
        errors: list[BaseException] = []

        def copy():
            try:
                with open(fifo, "rb", buffering=0) as src, open(tmp, "wb") as dst:
                    while True:
                        b = src.read(1 << 20)
                        if not b:
                            break
                        if errors:
                            continue                    # keep the SDK unblocked; the error is raised below
                        try:
                            dst.write(b)
                            test_kill_point("rrd")              # fault tests: killed half-way
                        except OSError as exc:
                            errors.append(exc)
                    if not errors:
                        dst.flush()
                        os.fsync(dst.fileno())
            except BaseException as exc:  # noqa: BLE001 - reported by the main thread
                errors.append(exc)

        th = threading.Thread(target=copy, name="rrd-copy", daemon=True)
        th.start()
        try:
            rec.save(str(fifo))
            log(rec)
            rec.flush(timeout_sec=FLUSH_TIMEOUT_S)
        finally:
            rec.disconnect()
            try:                                        # a copy still waiting for a writer gets EOF
                os.close(os.open(fifo, os.O_WRONLY | os.O_NONBLOCK))
            except OSError:
                pass
            th.join(FLUSH_TIMEOUT_S)
            fifo.unlink(missing_ok=True)
        if th.is_alive():
            raise TimeoutError(f"{out}: the Rerun SDK did not finish writing within {FLUSH_TIMEOUT_S:.0f} s")
        if errors:
            raise errors[0]


def spawn_viewer(path) -> None:
    """Open the Rerun viewer on a written .rrd (non-blocking; ``derive``, ``ingest`` and ``compare --spawn``)."""
    import subprocess
    import sys

    subprocess.Popen([sys.executable, "-m", "rerun", str(path)], stdout=subprocess.DEVNULL,
                     stderr=subprocess.DEVNULL, start_new_session=True)
