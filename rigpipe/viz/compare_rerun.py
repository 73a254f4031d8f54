"""Rerun recording of a comparison: measured and simulated on the same timelines.

Layout of the ``.rrd`` (entity paths)::

    compare/<quantity>/measured, compare/<quantity>/simulated    Scalars on timeline "time"
    spectrum/<quantity>/measured, spectrum/<quantity>/simulated  Scalars on timeline "frequency_Hz"
    bars/<quantity>/measured, bars/<quantity>/simulated          BarChart (abscissa in Hz)
    harmonics/<quantity>/measured, .../simulated                 BarChart of mesh-harmonic amplitudes
    metrics                                                      TextDocument (markdown tables)

The blueprint shows, per quantity (one tab each), the time series overlaid and
side by side, the amplitude spectra overlaid (as lines on the ``frequency_Hz``
timeline) and side by side as bar charts, and the metrics table.

Time series go through :func:`rigpipe.viz.rerun_log.send_series` (timelines
``time`` as ``timedelta64[ns]`` and ``sample``), the same as the store's own
``recording.rrd``; the spectra use ``rr.send_columns`` on ``frequency_Hz``.
"""
from __future__ import annotations

import math
import os
from pathlib import Path

import numpy as np

from rigpipe.fsutil import atomic_path
from rigpipe.compare.table import Comparison, comparison_markdown, quantity_label
from rigpipe.viz.rerun_log import send_series, spawn_viewer

MEASURED_COLOR = [31, 95, 191]
SIMULATED_COLOR = [217, 72, 15]
#: At most this many samples per time series in the .rrd (the start of the window; about
#: 1 s at the chain's usual 48 kHz grid — the store's own recording.rrd holds the whole record).
MAX_TIME_SAMPLES = 50_000
#: Spectra are shown up to (N + 0.5) mesh harmonics, max-pooled to at most this many bars.
MAX_BARS = 600


def _pool_max(f: np.ndarray, a: np.ndarray, n_out: int) -> tuple[np.ndarray, np.ndarray]:
    """Max-pool a spectrum to at most ``n_out`` bins (peaks survive, unlike averaging)."""
    if f.size <= n_out:
        return f, a
    k = int(math.ceil(f.size / n_out))
    m = (f.size // k) * k
    return f[:m].reshape(-1, k).mean(axis=1), a[:m].reshape(-1, k).max(axis=1)


def _band(s, n_harm: int) -> np.ndarray:
    f = np.asarray(s.freq)
    top = (n_harm + 0.5) * s.mesh_frequency_hz if math.isfinite(s.mesh_frequency_hz) and s.mesh_frequency_hz > 0 \
        else f[-1]
    if math.isfinite(s.band_hz) and s.band_hz > 0:
        top = min(top, 1.25 * s.band_hz)
    return f <= top


def blueprint(c: Comparison):
    """Side-by-side and overlaid views for every quantity, plus the metrics document."""
    import rerun.blueprint as rrb

    tabs = []
    for q in c.signals:
        name = quantity_label(q)
        tabs.append(rrb.Vertical(
            rrb.TimeSeriesView(origin=f"compare/{q}", name=f"{name}: overlaid"),
            rrb.Horizontal(
                rrb.TimeSeriesView(origin=f"compare/{q}/measured", name="measured"),
                rrb.TimeSeriesView(origin=f"compare/{q}/simulated", name="simulated"),
            ),
            # a time-series view plots against the time panel's timeline: pick frequency_Hz there
            rrb.TimeSeriesView(origin=f"spectrum/{q}", name=f"{name}: spectra overlaid (timeline frequency_Hz)"),
            rrb.Horizontal(
                rrb.BarChartView(origin=f"bars/{q}/measured", name="spectrum measured"),
                rrb.BarChartView(origin=f"bars/{q}/simulated", name="spectrum simulated"),
                rrb.BarChartView(origin=f"harmonics/{q}/measured", name="mesh harmonics measured"),
                rrb.BarChartView(origin=f"harmonics/{q}/simulated", name="mesh harmonics simulated"),
            ),
            name=name,
        ))
    main = rrb.Horizontal(
        rrb.Tabs(*tabs) if tabs else rrb.TextDocumentView(origin="metrics", name="metrics"),
        rrb.TextDocumentView(origin="metrics", name="metrics"),
        column_shares=[3, 1.3],
    )
    return rrb.Blueprint(main, rrb.TimePanel(state="collapsed", timeline="time"), collapse_panels=True)


def log_comparison(c: Comparison, rec, *, n_harmonics: int = 6, max_time_samples: int = MAX_TIME_SAMPLES) -> None:
    """Send a comparison to an open RecordingStream ``rec``."""
    import rerun as rr

    rr.log("metrics", rr.TextDocument(comparison_markdown(c), media_type=rr.MediaType.MARKDOWN),
           static=True, recording=rec)
    if getattr(c, "runup", None):         # a run-up: order cuts against speed (rigpipe.viz.runup_plots)
        from rigpipe.viz.runup_plots import log_runup_comparison

        log_runup_comparison(c, rec)
    for q, s in c.signals.items():
        unit = s.unit
        n = min(len(s.t), max_time_samples)
        for side, y, col in (("measured", s.measured, MEASURED_COLOR), ("simulated", s.simulated, SIMULATED_COLOR)):
            path = f"compare/{q}/{side}"
            rr.log(path, rr.SeriesLines(colors=[col], names=[f"{side} [{unit}]"]), static=True, recording=rec)
            send_series(rec, path, np.asarray(s.t[:n], dtype=np.float64), np.asarray(y[:n], dtype=np.float64))
        band = _band(s, n_harmonics)
        f = np.asarray(s.freq)[band]
        fk = np.round(f).astype(np.int64)
        for side, a, col in (("measured", s.amp_measured, MEASURED_COLOR), ("simulated", s.amp_simulated, SIMULATED_COLOR)):
            a = np.asarray(a)[band]
            # overlaid spectra: one Scalar per 1 Hz on a sequence timeline (max within each Hz)
            uk, first = np.unique(fk, return_index=True)
            amax = np.maximum.reduceat(a, first) if a.size else a
            path = f"spectrum/{q}/{side}"
            rr.log(path, rr.SeriesLines(colors=[col], names=[f"{side} amplitude [{unit}]"]), static=True, recording=rec)
            rr.send_columns(path, indexes=[rr.TimeColumn("frequency_Hz", sequence=uk)],
                            columns=rr.Scalars.columns(scalars=amax.astype(np.float64)), recording=rec)
            fb, ab = _pool_max(f, a, MAX_BARS)
            width = float(fb[1] - fb[0]) if fb.size > 1 else 1.0
            rr.log(f"bars/{q}/{side}", rr.BarChart(ab.astype(np.float64), abscissa=fb.astype(np.float64),
                                                   widths=np.full(fb.size, width, np.float32), color=col),
                   static=True, recording=rec)
        h = _harmonic_amplitudes(c, q)
        if h:
            ks = np.array(sorted(h), dtype=np.float64)
            for side, col in (("measured", MEASURED_COLOR), ("simulated", SIMULATED_COLOR)):
                vals = np.array([h[k][side] for k in sorted(h)], dtype=np.float64)
                rr.log(f"harmonics/{q}/{side}", rr.BarChart(np.nan_to_num(vals), abscissa=ks,
                                                            widths=np.full(ks.size, 0.6, np.float32), color=col),
                       static=True, recording=rec)


def _harmonic_amplitudes(c: Comparison, q: str) -> dict[int, dict[str, float]]:
    out: dict[int, dict[str, float]] = {}
    for r in c.rows:
        if r.quantity == q and r.metric.startswith("h") and r.metric.endswith("_amp"):
            try:
                k = int(r.metric[1:-4])
            except ValueError:
                continue
            out[k] = {"measured": r.measured, "simulated": r.simulated}
    return out


def write_rrd(c: Comparison, path: str | os.PathLike, *, spawn: bool = False,
              application_id: str = "rigpipe_compare") -> Path:
    """Write the comparison to ``path`` (.rrd, atomically); with ``spawn`` also open the viewer."""
    import rerun as rr

    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    with atomic_path(path) as tmp:
        rec = rr.RecordingStream(application_id)
        rec.save(str(tmp), default_blueprint=blueprint(c))
        log_comparison(c, rec)
        rec.flush()
        rec.disconnect()
    if spawn:
        spawn_viewer(path)
    return path

