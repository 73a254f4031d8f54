"""Run-up / run-down analysis of a derived record: order cuts, waterfall and resonances.

:func:`analyse` takes the derived signals of a record whose speed varies (what
:func:`rigpipe.derive.apply_chain` returns with ``unsteady="bin"``) and tracks the orders of
the reference shaft (:mod:`rigpipe.signal.orders`): mesh orders 1..N of the chain and the
shaft orders 1..2 of both wheels, for TE, LOA acceleration, each accelerometer and the
axial displacement. It gives:

- ``metrics`` (``metrics.json`` ``runup``): the settings (revolutions per window, overlap),
  the orders, the sweep's numbers (:func:`rigpipe.signal.orders.sweep_summary`) and the
  resonances of every order cut (speed, frequency, amplitude, amplification, −3 dB width,
  damping ratio, SNR, notes): peaks ≥ 3 dB above their baseline, ≥ 20 dB above the window's
  noise and ≥ :data:`REL_FLOOR` of the signal's largest order amplitude;
- ``cuts``: the order cuts (``runup.parquet``);
- ``waterfall``: each window's order spectrum (``waterfall.parquet``, long format: window,
  speed_rpm, signal, order, frequency_hz, amplitude), for the Campbell diagram.

An order above the chain's cut-off at a window's speed is filtered out by the chain; its
amplitude there is NaN (not an amplitude of zero). ``compare`` passes the simulated sweep through
:func:`analyse` with the measured settings, so both sides are tracked alike.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from rigpipe.errors import InputError
from rigpipe.signal import orders as od
from rigpipe.signal import resample

#: derived signals tracked (suffixes as in rigpipe.derive: lengths in m, accelerations in m/s²)
TRACKED_SUFFIXES = ("_m", "_m_s2")
#: signals left out (their low-pass parts are not vibration)
UNTRACKED = ("axial_long_m",)
SHAFT_ORDERS = 2
#: a resonance smaller than this fraction of the signal's largest order amplitude is not reported
#: (−40 dB: e.g. the numerical residue of a shaft order a model does not excite)
REL_FLOOR = 0.01
#: windows per record aimed at when choosing the revolutions per window
TARGET_WINDOWS = 24


@dataclass
class RunupResult:
    metrics: dict[str, Any]
    cuts: Any
    waterfall: Any
    tracking: od.OrderTracking | None = None
    notes: list[str] = field(default_factory=list)


def default_revolutions(total_revolutions: float) -> int:
    """Revolutions per window: about 1/:data:`TARGET_WINDOWS` of the record (overlap 0.5 doubles
    the windows), between 2 and 16; at least 4 when the record allows 24 windows of 4, so
    that the first shaft-order sidebands (1 order off a mesh order) are 4 bins away (outside
    the Hann main lobe of ±2 bins)."""
    r = int(round(total_revolutions / TARGET_WINDOWS))
    return int(min(16, max(2, r)))


def tracked_signals(signals: dict[str, np.ndarray]) -> list[str]:
    return [k for k in signals if k.endswith(TRACKED_SUFFIXES) and k != "time_s" and k not in UNTRACKED]


def analyse(signals: dict[str, np.ndarray], chain, *, teeth: tuple[int, int], revolutions: int | None = None,
            overlap: float = 0.5, natural_frequencies_hz=None, names: list[str] | None = None) -> RunupResult:
    """Order-track a derived record (module doc).

    Parameters
    ----------
    signals : derived signals (``time_s``, ``pinion_angle_rad`` or ``gear_angle_rad``, ...)
    chain : the resolved ProcessingChain (``rate_hz``, ``cutoff_hz``, ``harmonics``)
    teeth : (z_p, z_g)
    revolutions : per window (default :func:`default_revolutions`)
    overlap : of consecutive windows
    natural_frequencies_hz : of a model, recorded with the result (Campbell lines)
    names : signals to track (default every TE / acceleration / displacement signal)
    """
    import pandas as pd

    t = np.asarray(signals["time_s"], dtype=np.float64)
    ref = "pinion" if "pinion_angle_rad" in signals else "gear" if "gear_angle_rad" in signals else None
    if ref is None:
        raise InputError("run-up analysis: no shaft angle (pinion or gear encoder) to track orders with")
    ang = np.asarray(signals[f"{ref}_angle_rad"], dtype=np.float64)
    if ang[-1] < ang[0]:
        ang = -ang
    fs = float(chain.rate_hz)
    segs = resample.contiguous_runs(t, 1.5 / fs).tolist()
    total = float(sum(ang[b - 1] - ang[a] for a, b in segs)) / (2 * math.pi)
    R = int(revolutions) if revolutions else default_revolutions(total)
    orders = od.OrderSet.for_pair(teeth, reference=ref, mesh_orders=int(chain.harmonics), shaft_orders=SHAFT_ORDERS)
    names = names if names is not None else tracked_signals(signals)
    zr = teeth[0] if ref == "pinion" else teeth[1]
    max_order = (int(chain.harmonics) + 0.5) * zr
    tr = od.track(t, ang, {k: signals[k] for k in names}, orders, rate_hz=fs, revolutions=R, overlap=overlap,
                  max_order=max_order, segments=segs)
    cut = float(chain.cutoff_hz)
    cuts = tr.cuts
    above = cuts["frequency_hz"].to_numpy() > cut
    cuts.loc[above, "amplitude"] = np.nan
    summ = od.sweep_summary(tr.windows, orders, R)
    notes = list(summ["notes"])
    res_rows = []
    for s in names:
        top = float(np.nanmax(cuts.loc[cuts["signal"] == s, "amplitude"].to_numpy(), initial=0.0))
        for lb, o in orders.orders.items():
            sp, a, _, nz = tr.cut(s, lb, noise=True)
            for p in od.resonances(sp, a, o, sweep_rate_rpm_s=summ["sweep_rate_rpm_s"] or None, noise=nz):
                if p["amplitude"] >= REL_FLOOR * top:
                    res_rows.append({"signal": s, "order_label": lb, "order": o, **p})
    nfull = int(np.count_nonzero(above))
    if nfull:
        notes.append(f"{nfull} order amplitude(s) above the cut-off {cut:.0f} Hz at their window's speed are "
                     f"NaN (filtered by the chain)")
    # waterfall: windows x order bins per signal, long format
    wf = []
    bins = None
    for s, sp in tr.spectra.items():
        nb = sp.shape[1]
        bins = np.arange(nb) / R
        f = np.outer(tr.windows["speed_rpm"].to_numpy() / 60.0, bins)
        wf.append(pd.DataFrame({"window": np.repeat(tr.windows["window"].to_numpy(), nb).astype(np.int32),
                                "speed_rpm": np.repeat(tr.windows["speed_rpm"].to_numpy(), nb).astype(np.float32),
                                "signal": s, "order": np.tile(bins, len(tr.windows)).astype(np.float32),
                                "frequency_hz": f.reshape(-1).astype(np.float32),
                                "amplitude": sp.reshape(-1).astype(np.float32)}))   # display data: float32
    waterfall = pd.concat(wf, ignore_index=True) if wf else pd.DataFrame()
    if not waterfall.empty:
        waterfall["signal"] = pd.Categorical(waterfall["signal"], categories=names)
    units = {s: ("m" if s.endswith("_m") else "m/s^2") for s in names}
    metrics = {"reference": ref, "settings": {"revolutions": R, "overlap": float(overlap), "window": "hann",
                                              "max_order": float(max_order)},
               "orders": dict(orders.orders), "signals": names, "units": units, "sweep": summ,
               "resonances": res_rows, "notes": notes,
               "natural_frequencies_hz": None if natural_frequencies_hz is None else
               [float(v) for v in natural_frequencies_hz],
               "definitions": {
                   "amplification": "peak / baseline; baseline = the higher of the two minima bounding the peak "
                                    "(scipy.signal.peak_prominences bases)",
                   "damping_ratio": "half-power bandwidth (f2 - f1) / (2 f_n) at peak/sqrt(2) (Ewins 2000 eq. 4.7)",
                   "dwell_ratio": "time in the -3 dB band over the build-up time 1/(2 pi zeta f_n) = "
                                  "4 pi zeta^2 f_n^2 / sweep rate (Hz/s)"}}
    return RunupResult(metrics, cuts, waterfall, tr, notes)


def attach(res, *, teeth: tuple[int, int], signals: dict[str, np.ndarray] | None = None, **kw) -> None:
    """Add the run-up analysis to an unsteady :class:`rigpipe.derive.DeriveResult` (in place):
    ``res.runup`` and ``res.metrics["runup"]``; when it cannot be done, why goes to
    ``not_derived`` (the record is still derived). ``signals``: the derived columns to track
    (default ``res.signals``; a block-derived long record holds none in memory, and derive
    passes the tracked columns read from its derived.parquet)."""
    try:
        ru = analyse(res.signals if signals is None else signals, res.chain, teeth=teeth, **kw)
    except InputError as exc:
        res.not_derived["run-up order cuts"] = str(exc)
        res.metrics["runup"] = None
        return
    res.runup = ru
    res.metrics["runup"] = ru.metrics
    res.notes.extend(f"run-up: {n}" for n in ru.notes)


RUNUP_FILES = ("runup.parquet", "waterfall.parquet")


def tables(res) -> list[tuple[str, Any]]:
    """(file name, pyarrow Table) of a result's run-up outputs (none for a steady record)."""
    import pyarrow as pa

    ru = getattr(res, "runup", None)
    if ru is None:
        return []
    return [("runup.parquet", pa.Table.from_pandas(ru.cuts, preserve_index=False)),
            ("waterfall.parquet", pa.Table.from_pandas(ru.waterfall, preserve_index=False))]


def write_tables(st, res, write) -> list[str]:
    """Write the run-up tables of ``res`` into the store with ``write(table, path)`` (atomic) and
    return their file names; for a steady record, remove run-up files of an earlier derive."""
    done = []
    for name, table in tables(res):
        write(table, st.file(name))
        done.append(name)
    for name in RUNUP_FILES:
        if name not in done and st.file(name).exists():
            st.file(name).unlink()
    return done


def load(store) -> tuple[dict | None, Any, Any]:
    """(metrics["runup"], order cuts DataFrame, waterfall DataFrame) of a derived store; the
    frames are None when the store holds no run-up."""
    import json

    import pyarrow.parquet as pq

    mp = store.file("metrics.json")
    m = json.loads(mp.read_text()).get("runup") if mp.exists() else None
    cp, wp = store.file("runup.parquet"), store.file("waterfall.parquet")
    if not m or not cp.exists():
        return m, None, None
    return m, pq.read_table(cp).to_pandas(), (pq.read_table(wp).to_pandas() if wp.exists() else None)


def resonance_rows(runup_metrics: dict | None, *, limit: int | None = None) -> list[list[str]]:
    """Rows of the CLI resonance table: signal, order, speed, frequency, amplitude, ×, ζ, note."""
    if not runup_metrics:
        return []
    units = runup_metrics.get("units", {})
    rows = []
    rs = sorted(runup_metrics.get("resonances") or [], key=lambda r: (r["signal"], -r["amplitude"]))
    for r in rs[:limit] if limit else rs:
        z = r.get("damping_ratio")
        rows.append([r["signal"], r["order_label"], f"{r['speed_rpm']:.0f}", f"{r['frequency_hz']:.1f}",
                     f"{r['amplitude']:.3g} {units.get(r['signal'], '')}".strip(), f"{r['amplification']:.1f}",
                     "-" if z is None else f"{z:.3f}", "; ".join(r.get("notes") or []) or ""])
    return rows


RESONANCE_COLUMNS = ("signal", "order", "rpm", "Hz", "amplitude", "ampl.", "zeta", "note")
