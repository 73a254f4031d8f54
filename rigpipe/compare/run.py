"""``compare``, the domain: a derived store next to a bundled model, like with like.

Pure functions of a derived store and a card that return a
:class:`rigpipe.compare.table.Comparison`; nothing here ingests, locks or writes
files. Turning a recording into a store and writing ``comparison.json``,
``report.html`` and ``compare.rrd`` is orchestration, one layer up in
:mod:`rigpipe.compare_api` (beside :mod:`rigpipe.ingest_api`).

Steps (each named in the report):

1. **Store** (:func:`rigpipe.compare_api.open_store`): a derived store; its
   manifest holds the processing chain the measurement went through.
2. **Model.** The card (:func:`rigpipe.dynamics.cards.load_card`) plus the
   recording's rig description: its gear pair with its modifications and errors.
   A card that pins a different pair is refused unless ``use_card_pair``.
3. **Operating point** (:mod:`rigpipe.compare.operating`): mean pinion speed from
   the encoders, torque from the torque channel or else the rig description;
   refused when unsteady, flagged when outside the card's validity.
4. **Simulation** long enough to cover the measured analysis window plus the
   chain's filter start-up at both ends, at steady state (the card discards the
   transient).
5. **Sensor models** (:mod:`rigpipe.compare.sensors`): encoder angles, the
   accelerations of each accelerometer's mounting point along its axis, the
   probe's axial displacement — resampled onto the chain's grid (cubic spline).
6. **The stored chain** (:func:`rigpipe.derive.apply_chain`) applied to them:
   same rate, filters, cut-off, trimming, windows, spectral resolution.
7. **Tables** (:mod:`rigpipe.compare.table`): per quantity RMS, peak-to-peak,
   kurtosis, crest factor, mesh-harmonic amplitudes and frequencies, dominant
   peaks, ratio, relative difference, tolerance verdict; with a baseline
   (:func:`add_baseline`), the effect of the change measured against simulated
   (seed 003's table, docs/references.md).
8. **Outputs** (:func:`rigpipe.compare_api.write_outputs`): ``comparison.json``,
   ``report.html``, ``compare.rrd``.
"""
from __future__ import annotations

import json
import math
import platform
import time
from pathlib import Path
from typing import Any, Callable

import numpy as np

from rigpipe.compare.operating import (SPEED_BINNED_HINT, check_validity, measure_operating_point)
from rigpipe.compare.sensors import resample_many, sensor_models
from rigpipe.compare.table import (Comparison, SignalPair, effect_rows, metric_rows, parse_tolerances, quantity_order, sort_rows)
from rigpipe.errors import InputError
from rigpipe.store import sha256_file

#: derived signal name (rigpipe.derive) -> (quantity key, unit)
DERIVED_QUANTITIES = {
    "loa_acceleration_m_s2": ("loa_acc", "m/s^2"),
    "te_m": ("te", "m"),
    "axial_displacement_m": ("axial_disp", "m"),
    "axial_acceleration_m_s2": ("axial_acc", "m/s^2"),
    "axial_short_m": ("axial_short", "m"),
    "axial_long_m": ("axial_long", "m"),
}
#: what the standard quantities need from the recording (for "not compared" lines)
NEEDS = {"loa_acc": "needs both shaft encoders", "te": "needs both shaft encoders",
         "axial_disp": "needs an axial displacement probe", "axial_acc": "needs an axial displacement probe"}
N_PEAKS = 5
#: A measured and a simulated dominant peak are one peak when they are at most this many
#: spectral-resolution bins apart (both spectra share the chain's grid; a flat-top window's
#: maximum can move by one bin between two signals with the same tone).
PEAK_MATCH_BINS = 2.0
#: what compare tabulates from the simulated side: metrics, the amplitude spectrum and mesh harmonics.
#: The PSD, TSA and order spectra of the simulation are never used; the processing is the same
#: (rigpipe.derive.apply_chain ``outputs``).
COMPARED_OUTPUTS = frozenset({"amplitude"})


def quantity_of(derived_name: str) -> tuple[str, str] | None:
    """(quantity key, unit) of a derived signal, or None for signals not compared."""
    if derived_name in DERIVED_QUANTITIES:
        return DERIVED_QUANTITIES[derived_name]
    if derived_name.endswith("_m_s2") and not derived_name.endswith("angular_acceleration_rad_s2"):
        return f"acc:{derived_name[:-5]}", "m/s^2"
    return None


# --------------------------------------------------------------------------- helpers
def software_versions() -> dict[str, str]:
    import importlib.metadata as md

    out = {"python": platform.python_version()}
    for pkg in ("rigpipe", "numpy", "scipy", "pandas", "pyarrow", "matplotlib", "rerun-sdk", "numba", "mcap"):
        try:
            out[pkg] = md.version(pkg)
        except md.PackageNotFoundError:
            pass
    return out


def recording_origin_ns(manifest: dict) -> int | None:
    """The recording's start, int64 ns on the device clock: the manifest's ``time_origin_ns``
    (stores written since issue 11), else the earliest channel start."""
    for v in (manifest.get("time_origin_ns"), (manifest.get("derived") or {}).get("time_origin_ns")):
        if v is not None:
            return int(v)
    starts = [int(e["t_start_ns"]) for e in (manifest.get("channels") or {}).values()
              if isinstance(e, dict) and e.get("t_start_ns") is not None]
    return min(starts) if starts else None


def iso_utc(ns: int) -> str:
    """int64 ns since the Unix epoch as ISO-8601 UTC with nanoseconds (``2023-11-14T22:13:20.000000000Z``)."""
    import datetime as dt

    sec, frac = divmod(int(ns), 1_000_000_000)
    return dt.datetime.fromtimestamp(sec, tz=dt.timezone.utc).strftime("%Y-%m-%dT%H:%M:%S") + f".{frac:09d}Z"


#: A derived time larger than this (s) is absolute (epoch) rather than relative to the recording start.
_ABSOLUTE_TIME_S = 1e6


def recording_times(manifest: dict, window: tuple[float, float]) -> dict:
    """The recording's start (int64 ns and ISO-8601 UTC) and the analysis window in seconds from
    it. ``window`` is in the derived outputs' time base: seconds since ``time_origin_ns``, or
    (stores derived before issue 11) absolute epoch seconds, recognised by their size."""
    origin = recording_origin_ns(manifest)
    out: dict[str, Any] = {"recording_start_ns": origin,
                           "recording_start_utc": iso_utc(origin) if origin is not None else None}
    w0, w1 = float(window[0]), float(window[1])
    if abs(w0) > _ABSOLUTE_TIME_S:
        if origin is None:
            return out
        w0, w1 = w0 - origin * 1e-9, w1 - origin * 1e-9
    out["window_from_start_s"] = [w0, w1]
    return out


def _pair_differences(a, b) -> list[str]:
    """Geometry fields in which two GearPairSpecs differ (modifications and errors not included)."""
    out = []
    for f in ("teeth", "normal_module", "normal_pressure_angle", "helix_angle", "face_width", "profile_shift",
              "double_helical"):
        va, vb = getattr(a, f), getattr(b, f)
        if isinstance(va, tuple):
            same = len(va) == len(vb) and all(math.isclose(x, y, rel_tol=1e-9, abs_tol=1e-12) for x, y in zip(va, vb))
        elif isinstance(va, float):
            same = math.isclose(va, vb, rel_tol=1e-9, abs_tol=1e-12)
        else:
            same = va == vb
        if not same:
            out.append(f"{f} {va!r} vs {vb!r}")
    if a.center_distance is not None and b.center_distance is not None and \
            not math.isclose(a.center_distance, b.center_distance, rel_tol=1e-9):
        out.append(f"center_distance {a.center_distance!r} vs {b.center_distance!r}")
    return out


def resolve_pair(card, rig, use_card_pair: bool):
    """The gear pair to simulate and where it came from.

    The recording's pair (with its modifications and errors) by default. A card that
    pins a pair of different geometry is an error unless ``use_card_pair``.
    """
    rec_pair = rig.gear_pair
    card_pair = getattr(card, "gear_pair", None)
    if card_pair is None:
        return rec_pair, "recording (the card pins no pair)"
    diff = _pair_differences(card_pair, rec_pair)
    if not diff:
        return rec_pair, "recording (same geometry as the card's; the recording's modifications and errors)"
    if use_card_pair:
        return card_pair, f"card (differs from the recording's: {'; '.join(diff)})"
    raise InputError(f"--model {card.name}: the card's gear pair differs from the recording's "
                     f"({'; '.join(diff)}); pass --use-card-pair to simulate the card's pair")


def dominant_peaks(f: np.ndarray, amp: np.ndarray, n: int = N_PEAKS, *, min_hz: float = 0.0,
                   max_hz: float | None = None, separation_bins: int = 6) -> list[tuple[float, float]]:
    """The ``n`` largest local maxima of an amplitude spectrum, at least ``separation_bins`` apart
    (the flat-top window's main lobe is ±5 bins, so one tone gives one peak), largest first."""
    from scipy.signal import find_peaks

    f = np.asarray(f)
    a = np.asarray(amp)
    sel = (f > min_hz) & (f <= (max_hz if max_hz is not None else f[-1]))
    if np.count_nonzero(sel) < 3:
        return []
    fs, as_ = f[sel], a[sel]
    idx, _ = find_peaks(as_, distance=max(1, separation_bins))
    if idx.size == 0:
        return []
    top = idx[np.argsort(as_[idx])[::-1][:n]]
    return [(float(fs[i]), float(as_[i])) for i in top]


def _metric_dict(m: dict) -> dict[str, float]:
    """Our metric names from a derive metrics entry (rigpipe.signal.metrics.summary + harmonics).

    RMS is taken about the mean (the fluctuation; TE has its mean removed by the chain,
    accelerations have none), as seed 003 reports it.
    """
    rms = m.get("std") if m.get("std") is not None else m.get("rms")
    out = {"rms": rms, "p2p": m.get("peak_to_peak"), "kurtosis": m.get("kurtosis"), "crest": m.get("crest_factor")}
    for h in m.get("harmonics") or []:
        if h.get("shaft", "") == "" and h.get("amplitude") is not None:
            out[f"h{h['harmonic']}_amp"] = h["amplitude"]
            out[f"h{h['harmonic']}_freq"] = h["f_found"]
    return {k: float(v) for k, v in out.items() if v is not None and math.isfinite(float(v))}


def _amplitude(spec_df, name: str) -> tuple[np.ndarray, np.ndarray]:
    g = spec_df[(spec_df["signal"] == name) & (spec_df["kind"] == "amplitude")]
    return g["x"].to_numpy(), g["value"].to_numpy()


def align_for_display(meas: np.ndarray, sim: np.ndarray, max_lag: int) -> int:
    """Lag (samples, 0..max_lag) of ``sim`` that best matches ``meas`` (circular
    cross-correlation by FFT); only used to overlay the time series, never for metrics."""
    n = min(meas.size, sim.size, 1 << 16)
    if n < 8 or max_lag < 1:
        return 0
    a = meas[:n] - meas[:n].mean()
    b = sim[:n] - sim[:n].mean()
    r = np.fft.irfft(np.fft.rfft(a) * np.conj(np.fft.rfft(b)), n=n)
    lags = np.arange(0, min(max_lag, n - 1) + 1)
    # r[k] = sum a[i+k] b[i]: sim shifted right by k; we shift sim left by k, so use r[-k]
    k = int(lags[np.argmax(r[(-lags) % n])])
    return k


# --------------------------------------------------------------------------- the model side
def simulate_like_measured(card, spec, rig, store, op, chain, *, duration_s: float,
                           timings: dict | None = None):
    """Simulate at the operating point and pass the sensor models through the stored chain.

    Returns ``(DeriveResult of the simulation, SimResult, not_modelled list, sim info dict)``.
    """
    timings = timings if timings is not None else {}
    t0 = time.perf_counter()
    import warnings

    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        sim = card.simulate(spec, pinion_speed_rpm=op.pinion_speed_rpm, pinion_torque_Nm=op.pinion_torque_Nm,
                            duration_s=duration_s)
    # the card's own validity warnings repeat check_validity's messages; keep the others
    sim_warnings = sorted({str(w.message) for w in caught if w.category.__name__ != "ValidityWarning"})
    timings["simulate_s"] = time.perf_counter() - t0
    t1 = time.perf_counter()
    res, sm = through_chain(sim, spec, rig, store, chain, op.pinion_speed_rpm, card.name)
    timings["chain_s"] = time.perf_counter() - t1
    info = {"card": card.name, "model_type": getattr(card, "model_type", ""),
            "duration_s": float(sim.t[-1] - sim.t[0]), "sample_rate_hz": float(sim.fs), "grid_rate_hz": float(chain.rate_hz), "transient_discarded_s": sim.meta.get("transient_s"),
            "pinion_speed_rpm": op.pinion_speed_rpm, "pinion_torque_Nm": op.pinion_torque_Nm,
            "steady": sim.meta.get("steady"), "excitation": sim.meta.get("excitation"), "ltca": sim.meta.get("ltca"),
            "sensor_models": {k: v.formula for k, v in sm.channels.items()}, "warnings": sim_warnings}
    return res, sim, sm.not_modelled, info


def through_chain(sim, spec, rig, store, chain, pinion_speed_rpm: float, card_name: str, *, unsteady: str = "error",
                  outputs=COMPARED_OUTPUTS):
    """What each sensor of ``rig`` present in ``store`` sees of ``sim`` (:func:`sensor_models`),
    on the chain's grid, through the stored chain (:func:`rigpipe.derive.apply_chain`).
    Returns ``(DeriveResult, sensor models)``. ``pinion_speed_rpm`` is the mean speed the encoder
    angles are detrended by before the spline (any value close to the speed; a run-up's mean)."""
    from rigpipe.derive import apply_chain, base_radii

    sm = sensor_models(sim, rig)
    fs = float(chain.rate_hz)
    ts = np.asarray(sim.t, dtype=np.float64)
    n = int(math.floor((ts[-1] - ts[0]) * fs + 1e-9)) + 1
    grid = ts[0] + np.arange(n, dtype=np.float64) / fs
    grid = grid[grid <= ts[-1]]
    sim_rate = float(sim.fs)
    if sim_rate < 4.0 * float(chain.cutoff_hz):
        raise InputError(f"--model {card_name}: simulation rate {sim_rate:.0f} Hz is too coarse for the chain's "
                         f"cut-off {chain.cutoff_hz:.0f} Hz (need >= 4x)")
    present = set(store.channel_names)
    zp, zg = rig.gear_pair.teeth
    wp = pinion_speed_rpm * 2 * math.pi / 60.0
    cols: dict[str, tuple[np.ndarray, float | None]] = {}
    for name, ch in sm.channels.items():
        if ch.kind == "encoder" and name in present:
            w = wp if ch.shaft == "pinion" else wp * zp / zg
            cols[f"angle:{ch.shaft}"] = (ch.value, w)
    from rigpipe.signal import loa

    acc_dirs: dict[str, Any] = {}
    axial_name = None
    for s in rig.sensors:
        if s.name not in present or s.name not in sm.channels:
            continue
        ch = sm.channels[s.name]
        if s.kind == "accelerometer":
            stored = set((store.manifest["channels"].get(s.name) or {}).get("columns") or [])
            if {"x", "y", "z"} <= stored and s.calibration.axis not in ("x", "y", "z"):
                # a 3-axis reading is compared by its LOA component, as derive does
                cols[f"acc:{s.name}_loa"] = (sensor_models_loa(sim, s.shaft), None)
                continue
            cols[f"acc:{s.name}"] = (ch.value, None)
            acc_dirs[s.name] = s.direction
        elif s.kind == "displacement" and axial_name is None:
            axial_name = s.name
            cols["axial"] = (ch.value, None)
    g = resample_many(ts, cols, grid)
    angles = {k.split(":", 1)[1]: v for k, v in g.items() if k.startswith("angle:")}
    accs: dict[str, np.ndarray] = {k.split(":", 1)[1]: v for k, v in g.items() if k.startswith("acc:")}
    for name, d in acc_dirs.items():
        p = loa.project_onto_loa(accs[name], d)
        if p is not None and not (isinstance(d, str) and d.lower() == "loa"):
            accs[f"{name}_loa"] = p
    axial = g.get("axial")
    rb = base_radii(spec)
    res = apply_chain(chain, grid, pinion_angle=angles.get("pinion"), gear_angle=angles.get("gear"),
                      accelerations=accs, axial_displacement=axial, base_radii=rb, teeth=(int(zp), int(zg)),
                      nominal_pinion_rpm=pinion_speed_rpm, unsteady=unsteady, outputs=outputs)
    return res, sm

def sensor_models_loa(sim, shaft: str) -> np.ndarray:
    """LOA (y) acceleration of a shaft's body, for 3-axis accelerometers compared by their LOA component."""
    from rigpipe.sensing import body_motion

    v, _ = body_motion(sim, shaft or "pinion", np.array([0.0, 1.0, 0.0]), 2)
    return v


# --------------------------------------------------------------------------- one side by side
def compare_one(store, card, *, use_card_pair: bool = False, progress: Callable[[float, str], None] | None = None,
                max_speed_spread: float | None = None) -> Comparison:
    """Compare one derived store with a card (no baseline, no files written)."""
    import pyarrow.parquet as pq

    from rigpipe.derive import ProcessingChain

    say = progress or (lambda f, w: None)
    timings: dict[str, float] = {}
    rig = store.rig
    m = store.manifest
    chain = ProcessingChain.from_dict(m["processing_chain"])
    metrics_path = store.file("metrics.json")
    if not metrics_path.exists() or not store.file("derived.parquet").exists():
        err = (m.get("derived") or {}).get("error")
        raise InputError(f"{store.path}: not derived{f' ({err})' if err else ''}; run `rigpipe derive {store.path}`")
    meas_metrics = json.loads(metrics_path.read_text())
    derived = pq.read_table(store.file("derived.parquet")).to_pandas()
    tm = derived["time_s"].to_numpy()
    window = (float(tm[0]), float(tm[-1]))
    if not meas_metrics.get("stationary", True):
        sp = meas_metrics.get("speed") or {}
        raise InputError(f"{store.path}: pinion speed varies ±{100 * float(sp.get('variation', math.nan)):.1f} % "
                         f"({sp.get('min_rpm', math.nan):.1f}–{sp.get('max_rpm', math.nan):.1f} rpm): too unsteady "
                         f"for a stationary comparison; {SPEED_BINNED_HINT}")
    say(0.1, "operating point")
    spread = 2.0 * chain.max_speed_variation if max_speed_spread is None else max_speed_spread
    angle = None
    for shaft, factor in (("pinion", 1.0), ("gear", rig.gear_pair.teeth[1] / rig.gear_pair.teeth[0])):
        col = f"{shaft}_angle_rad"
        enc = rig.encoder(shaft)
        if col in derived.columns and enc is not None:
            angle = (tm, derived[col].to_numpy() * factor,
                     enc.name if shaft == "pinion" else f"{enc.name} × z_g/z_p")
            break
    op = measure_operating_point(store, window, max_spread=spread, angle=angle)
    spec, pair_source = resolve_pair(card, rig, use_card_pair)
    warnings = check_validity(op, getattr(card, "validity", None), card.name)
    tols, eff_tols = parse_tolerances(getattr(card, "tolerances", None), f"{card.path}: tolerances")
    # simulate the analysis window plus the chain's trimmed filter start-up at each end
    duration = (window[1] - window[0]) + 2.0 * float(chain.trim_s) + 4.0 / float(chain.rate_hz)
    say(0.25, f"simulate {card.name} ({duration:.2f} s)")
    sim_res, sim, not_modelled, sim_info = simulate_like_measured(card, spec, rig, store, op, chain,
                                                                  duration_s=duration, timings=timings)
    say(0.7, "tables")
    t2 = time.perf_counter()
    meas_spec = pq.read_table(store.file("spectra.parquet"), filters=[("kind", "=", "amplitude")]).to_pandas()
    sim_spec = sim_res.spectra
    rows = []
    signals: dict[str, SignalPair] = {}
    not_compared: list[tuple[str, str]] = []
    noise: dict[str, Any] = {}
    mesh = float(chain.mesh_hz)
    shaft_hz = {k: float(v) for k, v in (getattr(chain, "shaft_hz", None) or {}).items() if v}
    rev_shaft = min(shaft_hz, key=shaft_hz.get) if shaft_hz else ""
    rev_hz = shaft_hz.get(rev_shaft, math.nan)
    msig = meas_metrics.get("signals", {})
    nm_reasons = dict(not_modelled)
    ssig = sim_res.metrics.get("signals", {})
    for name in list(msig):
        q = quantity_of(name)
        if q is None:
            continue
        qk, unit = q
        if name not in ssig:
            sensor = name[:-5] if name.endswith("_m_s2") else name
            sensor = sensor[:-4] if sensor.endswith("_loa") and sensor[:-4] in nm_reasons else sensor
            why = nm_reasons.get(sensor) or sim_res.not_derived.get(name) or "the model gives no such signal"
            not_compared.append((qk, f"not modelled: {why}"))
            continue
        mm, sm_ = _metric_dict(msig[name]), _metric_dict(ssig[name])
        rows += metric_rows(qk, unit, mm, sm_, tols)
        fm, am = _amplitude(meas_spec, name)
        fsim, asim = _amplitude(sim_spec, name)
        ms = derived[name].to_numpy()
        ss = np.asarray(sim_res.signals[name])
        nn = min(ms.size, ss.size)
        lag = align_for_display(ms, ss, int(round(float(chain.rate_hz) / mesh)) if mesh > 0 else 0)
        ss_d = np.roll(ss, -lag)[:nn]
        fmax = float(chain.cutoff_hz)
        pm = dominant_peaks(fm, am, min_hz=5 * float(chain.resolution_hz), max_hz=fmax)
        ps = dominant_peaks(fsim, asim, min_hz=5 * float(chain.resolution_hz), max_hz=fmax)
        if fm.size and fsim.size and fm.size == fsim.size:
            freq, amp_s = fm, asim
        else:
            freq, amp_s = fm, np.interp(fm, fsim, asim) if fsim.size else np.full(fm.size, np.nan)
        signals[qk] = SignalPair(qk, unit, tm[:nn] - tm[0], ms[:nn], ss_d, freq, am, amp_s, mesh, fmax, pm, ps,
                                 revolution_hz=rev_hz, revolution_shaft=rev_shaft,
                                 peak_match_hz=PEAK_MATCH_BINS * float(chain.resolution_hz))
        nf = msig[name].get("noise_floor") or {}
        if nf:
            noise[qk] = {"noise_floor": nf, "snr_db": msig[name].get("snr_db"), "unit": unit}
            snr = msig[name].get("snr_db")
            if snr is not None and math.isfinite(float(snr)) and float(snr) < 6.0:
                warnings.append(f"measured {qk} is only {float(snr):.1f} dB above its noise floor: its RMS is "
                                f"largely measurement noise")
    signals = {k: signals[k] for k in sorted(signals, key=quantity_order)}
    # what the card could be compared on but the recording lacks, and what the model cannot produce
    have = {r.quantity for r in rows} | {q for q, _ in not_compared}
    nd = (m.get("derived") or {}).get("not_derived") or meas_metrics.get("not_derived") or {}
    wanted = {q for (q, _m) in tols if q != "*"} | {"loa_acc", "te"}
    if "z_p" in sim.dof:
        wanted |= {"axial_disp", "axial_acc"}
    for q in sorted(wanted - have):
        dname = next((k for k, v in DERIVED_QUANTITIES.items() if v[0] == q), None)
        why = nd.get(dname) if dname else None
        if why is None:
            why = f"{NEEDS.get(q, 'needs a sensor')} (none in the recording)"
        not_compared.append((q, f"not measured: {why}"))
    listed = {q.split(":", 1)[-1].removesuffix("_loa") for q, _ in not_compared}
    for s, why in not_modelled:
        if s not in listed:
            not_compared.append((s, f"not modelled: {why}"))
    timings["tables_s"] = time.perf_counter() - t2
    opd = op.as_dict()
    opd.update(recording_times(m, window))
    model = model_summary(card, pair_source, eff_tols)
    inputs = input_hashes(m, card)
    c = Comparison(recording=str(m["input"]["path"]), model=model, operating_point=opd,
                   processing_chain=chain.to_dict(), rows=sort_rows(rows), signals=signals, not_compared=not_compared,
                   warnings=warnings + list(sim_info.get("warnings", [])) + [f"simulated side: {n}" for n in sim_res.notes],
                   versions=software_versions(), inputs=inputs,
                   simulation=sim_info, timings=timings, noise=noise)
    return c


# --------------------------------------------------------------------------- a store, and the effect of a change
def is_runup(st) -> bool:
    """Whether a derived store holds a run-up analysis (unsteady record, rigpipe.runup)."""
    p = st.file("metrics.json")
    if not p.exists():
        return False
    m = json.loads(p.read_text())
    return not m.get("stationary", True) and bool(m.get("runup"))


def compare_store(st, card, *, use_card_pair: bool = False, max_speed_spread: float | None = None,
                  progress: Callable[[float, str], None] | None = None, with_baseline: bool = False) -> Comparison:
    """One derived store against a card: a run-up / run-down swept over its measured speed trace
    (:func:`rigpipe.compare.runup.compare_runup`), else :func:`compare_one` at its operating point.
    ``with_baseline``: the caller will add a baseline (:func:`add_baseline`), which a run-up refuses."""
    if is_runup(st):                 # a run-up / run-down: the model swept over the measured speed trace
        if with_baseline:
            raise InputError(f"--baseline: the effect of a change is compared at one steady operating point; "
                             f"{st.path} is a run-up (compare each run-up with the model on its own)")
        from rigpipe.compare.runup import compare_runup

        return compare_runup(st, card, use_card_pair=use_card_pair, progress=progress)
    return compare_one(st, card, use_card_pair=use_card_pair, max_speed_spread=max_speed_spread, progress=progress)


def add_baseline(c: Comparison, b: Comparison) -> Comparison:
    """``c`` with the baseline ``b`` (same card): the effect of the change baseline -> this one,
    measured against simulated (:func:`rigpipe.compare.table.effect_rows`), the baseline's inputs,
    and a warning for each RMS / first-harmonic change that goes the other way in the model."""
    c.baseline = b
    c.effects = effect_rows(c.rows, b.rows, tolerance_pp=c.model.get("effect_tolerances_pp") or None)
    c.inputs.update(b.inputs)
    for e in c.effects:
        if e.same_direction is False and e.metric in ("rms", "h1_amp"):
            c.warnings.append(f"{e.quantity} {e.metric}: the change goes the other way in the model "
                              f"({100 * e.measured_change:+.1f} % measured, {100 * e.simulated_change:+.1f} % simulated)")
    return c


def model_summary(card, pair_source: str, eff_tols: dict) -> dict:
    """The card as ``comparison.json`` / the report describe it."""
    return {"name": card.name, "kind": getattr(card, "model_type", ""), "title": getattr(card, "description", ""),
            "path": str(getattr(card, "path", "")),
            "sources": list((getattr(card, "raw", {}) or {}).get("_model_sources", [])),
            "parameter_sources": dict(getattr(card, "sources", {}) or {}),
            "chosen_by_us": list(getattr(card, "chosen", []) or []),
            "tolerances": dict(getattr(card, "tolerances", {}) or {}),
            "validity": {k: list(v) for k, v in (getattr(card, "validity", {}) or {}).items()},
            "pair_source": pair_source, "effect_tolerances_pp": eff_tols}


def input_hashes(manifest: dict, card) -> dict[str, str]:
    """SHA-256 of the recording (from the manifest) and of the card file."""
    inputs = {str(manifest["input"]["path"]): manifest["input"]["sha256"]}
    if getattr(card, "path", None) and Path(card.path).exists():
        inputs[str(card.path)] = sha256_file(card.path)
    return inputs


