"""The derive step: raw channels -> TE, LOA acceleration, axial displacement,
metrics and spectra, with the whole processing recorded as a
:class:`ProcessingChain`.

Two entry points:

``apply_chain(chain, time_s, pinion_angle=..., gear_angle=..., accelerations=..., axial_displacement=..., ...)``
    Pure: arrays in, :class:`DeriveResult` out. ``compare`` calls it with
    *simulated* angles and accelerations and the chain recorded in a store's
    manifest, so the model goes through exactly the processing the measurement did.

``derive_store(store_path, **settings)``
    Reads a channel store, turns encoder edges / position counts into angles (with
    the graduation correction), calibrates the sampled channels, puts everything on
    one uniform grid, calls :func:`apply_chain`, and writes ``derived.parquet``,
    ``metrics.json`` and ``spectra.parquet`` atomically, recording the chain in the
    manifest (``processing_chain``).

Physics: seed 003 "Experimental Setup and Validation"
(Δẍ = φ̈p·Rbp − φ̈g·Rbg, two encoders, 40 MHz counter), seed 004
seed 004 §2 (axial displacement), seed 001 §4 (RMS, kurtosis),
docs/encoder-noise.md (noise floor, default cut-off).
"""
from __future__ import annotations

import dataclasses
import json
import math
import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable

import numpy as np

from rigpipe.errors import InputError
from rigpipe.signal import differentiate as dif
from rigpipe.signal import loa, metrics as met, noise, resample, spectra
from rigpipe.signal import scalars as _scalars

UNSTEADY_CHOICES = ("error", "bin")
#: what :func:`apply_chain` can compute beyond the signals and their summary metrics
OUTPUTS = frozenset({"amplitude", "psd", "tsa", "order"})


# --------------------------------------------------------------------------- the chain
@dataclass
class ProcessingChain:
    """Every choice of the measurement chain, recorded in the manifest.

    Unset (None) numbers are resolved from the content by :meth:`resolved`; the
    manifest holds the resolved chain, so re-applying it is exact.

    Attributes
    ----------
    harmonics : mesh harmonics analysed, 1..N (default 3; the encoder-noise note
        shows the LOA noise floor growing as f_co^2.5, +0.6 % bias at 5 and +15 % at
        10 harmonics with 3 µm of TE, so 3 is the default)
    samples_per_period : grid samples per period of harmonic N (≥ 20)
    rate_hz : uniform grid rate (default ``ceil(20·N·f_m / 1 kHz)·1 kHz``)
    cutoff_hz : band limit of every derived signal (default (N + 0.5)·f_m)
    transition_hz : FIR transition width (default 0.4·f_m: harmonic N in the flat
        passband, N+1 in the stopband)
    method : differentiation, ``fir`` | ``butter`` | ``savgol`` | ``spectral``
    ripple_db : FIR passband ripple / stopband attenuation (60 dB: 0.1 %)
    interpolation : angle against edge time (``pchip``)
    graduation_correction : estimate and apply the line-spacing errors
    graduation_exclude_width : also exclude orders k·z ± width from the correction
    graduation_min_revolutions : fewer revolutions -> no correction (motion not synchronous
        with the shaft, e.g. the other wheel's runout, averages out only as 1/√revs)
    resolution_hz : spectrum bin spacing (default a tenth of the slowest shaft frequency)
    spectrum_window, psd_window, overlap, averaging : Welch parameters
    n_sidebands : shaft-order sidebands reported per mesh harmonic
    order_resolution : order-spectrum resolution (orders)
    trim_s : time cut from each end after filtering (default: filter length; for ``spectral``
        the tapered ends, end_taper × the record)
    max_speed_variation : ± fraction of speed allowed for a stationary analysis
    speed_bins : number of speed bins for speed-binned RMS
    mesh_hz, shaft_hz : resolved mesh and shaft frequencies (from the measured speed)
    reduced : a chain for encoders too slow for the mesh (e.g. 1 kHz CAN position frames at a
        783 Hz mesh): the cut-off (default 0.8 × the slowest source's Nyquist) may lie below the
        mesh frequency; speeds, TE and Δẍ of the shaft orders below it are derived, mesh
        harmonics are not (``not_derived`` and ``metrics["reduced"]`` say so). Grid rate default
        20 samples per period of the cut-off, transition 0.25 × the cut-off. ``rigpipe ingest``
        chooses it when the mesh is above a source's Nyquist frequency.
    trend_interval_s : length of one row of ``trends.parquet`` (metrics over time), s (default 1 s:
        about 17 revolutions at 1000 rpm, a thermal or run-in drift resolved well within a minute)
    """

    harmonics: int = 3
    samples_per_period: int = 20
    rate_hz: float | None = None
    cutoff_hz: float | None = None
    transition_hz: float | None = None
    method: str = "fir"
    ripple_db: float = 60.0
    butter_order: int = 8
    savgol_polyorder: int = 4
    end_taper: float = 0.02
    interpolation: str = "pchip"
    antialias: str = "polyphase Kaiser FIR (beta 8) at the grid Nyquist before decimation"
    graduation_correction: bool = True
    graduation_exclude_width: int = 0
    graduation_min_revolutions: int = 20
    resolution_hz: float | None = None
    spectrum_window: str = "flattop"
    psd_window: str = "hann"
    overlap: float = 0.5
    averaging: str = "mean"
    n_sidebands: int = 2
    order_resolution: float = 0.25
    trim_s: float | None = None
    max_speed_variation: float = 0.02
    speed_bins: int = 10
    mesh_hz: float | None = None
    shaft_hz: dict[str, float] = field(default_factory=dict)
    reduced: bool = False
    trend_interval_s: float = 1.0
    version: int = 1

    # ------------------------------------------------------------------ (de)serialise
    def to_dict(self) -> dict:
        return dataclasses.asdict(self)

    @classmethod
    def from_dict(cls, d: dict) -> "ProcessingChain":
        names = {f.name for f in dataclasses.fields(cls)}
        unknown = sorted(set(d) - names)
        if unknown:
            raise InputError(f"processing_chain: unknown setting(s) {', '.join(unknown)} "
                             f"(known: {', '.join(sorted(names))})")
        return cls(**d)

    @classmethod
    def from_settings(cls, **settings) -> "ProcessingChain":
        """Build from keyword settings (CLI / notebook), rejecting unknown names."""
        return cls.from_dict({k: v for k, v in settings.items() if v is not None})

    # ------------------------------------------------------------------ resolve
    def resolved(self, mesh_hz: float, shaft_hz: dict[str, float], *, mesh_hz_max: float | None = None) -> "ProcessingChain":
        """A copy with every unset number filled from the mesh and shaft frequencies."""
        if self.method not in dif.METHODS:
            raise InputError(f"method: {self.method!r} is not one of {', '.join(dif.METHODS)}")
        if self.harmonics < 1:
            raise InputError(f"harmonics: {self.harmonics} must be ≥ 1")
        if self.samples_per_period < 20 and self.rate_hz is None:
            raise InputError(f"samples_per_period: {self.samples_per_period} must be ≥ 20")
        c = dataclasses.replace(self, shaft_hz=dict(self.shaft_hz))
        if c.mesh_hz is None:
            c.mesh_hz = float(mesh_hz)
        if not c.shaft_hz:
            c.shaft_hz = {k: float(v) for k, v in shaft_hz.items()}
        top = max(mesh_hz_max or c.mesh_hz, c.mesh_hz)
        if c.reduced:
            if c.cutoff_hz is None:
                raise InputError("reduced: a reduced chain needs cutoff_hz (below the slowest source's Nyquist "
                                 "frequency; derive_store and apply_chain set it from the sources)")
            if c.rate_hz is None:
                c.rate_hz = resample.choose_rate(c.cutoff_hz, 1, c.samples_per_period)
            if c.transition_hz is None:
                c.transition_hz = 0.25 * c.cutoff_hz
        if c.rate_hz is None:
            c.rate_hz = resample.choose_rate(top, c.harmonics, c.samples_per_period)
        if c.cutoff_hz is None:
            c.cutoff_hz = (c.harmonics + 0.5) * top
        if c.transition_hz is None:
            c.transition_hz = 0.4 * c.mesh_hz
        dif.check_cutoff(c.cutoff_hz, c.rate_hz, mesh_hz=None if c.reduced else c.mesh_hz)
        if c.resolution_hz is None:
            c.resolution_hz = spectra.default_resolution(c.shaft_hz) if c.shaft_hz else c.mesh_hz / 50.0
        c.resolution_hz = spectra.round_resolution(c.rate_hz, c.resolution_hz)
        if c.trim_s is None:
            if c.method == "fir":
                n = dif.kernel_length(c.rate_hz, c.cutoff_hz, c.transition_hz, c.ripple_db)
            elif c.method == "savgol":
                n = dif.savgol_window(c.rate_hz, c.cutoff_hz, max(c.savgol_polyorder, 2))
            elif c.method == "butter":
                n = int(8 * c.rate_hz / c.cutoff_hz) * c.butter_order
            else:
                n = None          # spectral: a fraction of the record, set by apply_chain
            c.trim_s = None if n is None else (n + 64) / c.rate_hz
        return c


# --------------------------------------------------------------------------- result
@dataclass
class DeriveResult:
    """Derived signals on the grid, metrics and spectra.

    Attributes
    ----------
    signals : dict name -> array (``time_s`` first; SI, the unit in the name)
    metrics : JSON-able dict (what goes to ``metrics.json``)
    spectra : pandas DataFrame, long format: signal, kind, x, value, x_unit, unit
    chain : the resolved :class:`ProcessingChain`
    not_derived : dict quantity -> why it could not be derived
    notes : list of str
    time_origin_ns : int64 ns on the device clock that ``time_s`` is relative to (the
        recording's first device time; 0 for arrays given without a clock)
    """

    signals: dict[str, np.ndarray]
    metrics: dict[str, Any]
    spectra: Any
    chain: ProcessingChain
    not_derived: dict[str, str] = field(default_factory=dict)
    notes: list[str] = field(default_factory=list)
    time_origin_ns: int = 0
    runup: Any = None     # rigpipe.runup.RunupResult of an unsteady record (order cuts, resonances)

    def frame(self):
        import pandas as pd

        return pd.DataFrame(self.signals)


# --------------------------------------------------------------------------- apply_chain
def apply_chain(chain: ProcessingChain, time_s: np.ndarray, *, pinion_angle: np.ndarray | None = None,
                gear_angle: np.ndarray | None = None, accelerations: dict[str, np.ndarray] | None = None,
                axial_displacement: np.ndarray | None = None, base_radii: tuple[float, float] | None = None,
                teeth: tuple[int, int], nominal_pinion_rpm: float | None = None,
                source_nyquist_hz: dict[str, float] | None = None, encoders: dict[str, dict] | None = None,
                unsteady: str = "error", fit_to_sources: bool = False, not_derived: dict[str, str] | None = None,
                notes: list[str] | None = None, extra_metrics: dict | None = None,
                outputs: set[str] | frozenset[str] | None = None, time_origin_ns: int = 0,
                segments: list[tuple[int, int]] | None = None) -> DeriveResult:
    """Apply a processing chain to signals on a common time axis.

    Parameters
    ----------
    chain : ProcessingChain
        Resolved (from a manifest) or not (numbers are then resolved from the content).
    time_s : (n,) array
        Sample times (s, relative to ``time_origin_ns``: never absolute epoch seconds,
        whose float64 resolves only ~238 ns). When not uniform at ``chain.rate_hz`` the inputs are
        resampled onto that grid (monotone cubic for angles, cubic spline otherwise,
        anti-alias FIR before any decimation).
    pinion_angle, gear_angle : (n,) arrays, rad, optional
        Shaft angles, growing in the drive direction (a decreasing angle is flipped).
    accelerations : dict name -> (n,) array, m/s², optional
        Accelerometer signals already in SI (e.g. projected onto the line of action).
    axial_displacement : (n,) array, m, optional
    base_radii : (Rbp, Rbg), m
        Needed for TE and LOA acceleration.
    teeth : (z_p, z_g)
    nominal_pinion_rpm : float, optional
        Used for the mesh frequency when no encoder is given.
    source_nyquist_hz : dict channel -> Nyquist of its source sampling, optional
        The cut-off must stay below each (a 1 kHz CAN encoder cannot give 783 Hz).
    encoders : dict shaft -> encoder description for the closed-form noise floor
        (``{"type": "edges", "lines": N, "counter_clock_hz": fc}`` or
        ``{"type": "position", "counts_per_rev": C, "rate_hz": fs}``), optional.
    unsteady : ``"error"`` (InputError when the speed varies more than
        ``max_speed_variation``) or ``"bin"`` (skip the stationary spectra, give
        speed-binned RMS).
    fit_to_sources : when the cut-off is not set, lower ``harmonics`` so that the
        cut-off stays below every source's Nyquist frequency (used by ingest; noted).
    outputs : set of str, optional
        What to compute besides the derived signals and their summary metrics (always
        computed): ``"amplitude"`` (amplitude spectrum and mesh harmonics), ``"psd"``
        (Welch PSD, noise floor, SNR), ``"tsa"`` and ``"order"`` (angle-domain
        time-synchronous average and order spectrum per shaft). Default: all of
        :data:`OUTPUTS`. It selects what is computed, never how: the chain applied is
        the same, so what is computed is bit-identical to a full run (``compare``
        asks for ``{"amplitude"}``).
    time_origin_ns : int
        The int64 device time (ns) ``time_s`` is relative to; recorded in the result and
        its metrics (``time_origin_ns``).
    segments : list of (start, stop), optional
        Index ranges of ``time_s`` over which the inputs are contiguous, for a record with
        gaps (dropped blocks): default one segment, the whole record. Nothing is
        interpolated, filtered, differentiated or transformed across a segment boundary:
        each segment is put on the grid, filtered and trimmed by ``trim_s`` at both ends
        on its own (one shorter than the filter start-up is left out, with a note; none
        long enough is an InputError). The signals are the trimmed segments one after the
        other (``time_s`` jumps over each gap); metrics are over all of them (the RMS of
        the concatenation is the length-weighted combination), spectra are Welch averages
        over the windows of all segments (:func:`rigpipe.signal.spectra.welch_segments`),
        TSAs average all whole revolutions. Angles must be exact across a gap (encoder
        edge index), so TE keeps one offset. ``metrics["segments"]`` says what was used.

    Returns
    -------
    DeriveResult
    """
    if unsteady not in UNSTEADY_CHOICES:
        raise InputError(f"unsteady: {unsteady!r} is not one of {', '.join(UNSTEADY_CHOICES)}")
    want = OUTPUTS if outputs is None else frozenset(outputs)
    if want - OUTPUTS:
        raise InputError(f"outputs: unknown {', '.join(sorted(want - OUTPUTS))} (known: {', '.join(sorted(OUTPUTS))})")
    nd: dict[str, str] = dict(not_derived or {})
    nts: list[str] = list(notes or [])
    t = np.asarray(time_s, dtype=np.float64)
    if t.size < 16 or np.any(np.diff(t) <= 0):
        raise InputError(f"time_s: need ≥ 16 strictly increasing times (got {t.size})")
    zp, zg = int(teeth[0]), int(teeth[1])
    acc = dict(accelerations or {})
    inputs = {"pinion_angle": pinion_angle, "gear_angle": gear_angle, "axial_displacement": axial_displacement, **acc}
    for k, v in inputs.items():
        if v is not None:
            if np.asarray(v).shape != t.shape:
                raise InputError(f"{k}: {np.asarray(v).shape} samples, time_s has {t.shape}")
            met.check_finite(v, k, t)
    angles = {}
    for shaft, a in (("pinion", pinion_angle), ("gear", gear_angle)):
        if a is None:
            continue
        a = np.asarray(a, dtype=np.float64)
        if a[-1] < a[0]:
            a = -a
            nts.append(f"{shaft} angle decreases; taken with the opposite sign (drive direction positive)")
        angles[shaft] = a

    # ---- contiguous segments (a record with gaps: nothing is filtered or transformed across one)
    segs = _check_segments(segments, t.size)
    seg_dur = [float(t[b - 1] - t[a]) for a, b in segs]
    dur = float(sum(seg_dur))
    if not dur > 0:
        raise InputError(f"time_s: the segments span no time ({len(segs)} segment(s))")

    def mean_rate(x):        # Δx over the segments / their duration (exact angles stay exact across a gap)
        return sum(float(x[b - 1] - x[a]) for a, b in segs) / dur

    # ---- mesh and shaft frequencies from the measured speed
    if "pinion" in angles:
        p_rpm = mean_rate(angles["pinion"]) * 60 / (2 * np.pi)
    elif "gear" in angles:
        p_rpm = mean_rate(angles["gear"]) * 60 / (2 * np.pi) * zg / zp
    elif nominal_pinion_rpm:
        p_rpm = float(nominal_pinion_rpm)
        nts.append(f"no shaft encoder: mesh frequency from the rig's nominal speed {p_rpm:.1f} rpm")
    else:
        raise InputError("no shaft encoder and no nominal speed: cannot set the mesh frequency")
    # speed range (20 chunks, none across a gap), for the grid rate of a run-up
    rng_rpm = None
    ref_shaft = "pinion" if "pinion" in angles else "gear" if "gear" in angles else None
    if ref_shaft is not None:
        a = angles[ref_shaft]
        idx = np.linspace(0, t.size - 1, 21).astype(np.int64)
        rng_rpm = _speed_range(t[idx], a[idx], np.searchsorted(np.array([sa for sa, _ in segs]), idx, side="right") - 1,
                               [(t[sa], t[sb - 1], a[sa], a[sb - 1]) for sa, sb in segs],
                               1.0 if ref_shaft == "pinion" else zg / zp)
    ch = _resolve_chain(chain, p_rpm, rng_rpm, seg_dur, source_nyquist_hz, fit_to_sources, zp, zg, nts, nd)
    fs = ch.rate_hz
    n_trim = int(math.ceil(ch.trim_s * fs))
    # one reference per shaft for the whole record (time T, angle A, speed Ω; the gear's Ω at the
    # exact ratio): angles enter the chain as their residual about it, so TE and the derivatives
    # never difference two large angles, and every segment shares the TE offset
    T = float(t[segs[0][0]])
    refs = _references(angles, segs[0][0], T, p_rpm, zp, zg)
    kw = _filter_kw(ch)
    pieces: list[dict[str, np.ndarray]] = []
    skipped: list[float] = []
    for a, b in segs:
        ts = t[a:b]
        d_s = float(ts[-1] - ts[0])
        uniform = ts.size >= 2 and abs((ts.size - 1) / d_s - fs) <= 1e-6 * fs and np.allclose(
            np.diff(ts), 1.0 / fs, rtol=1e-6, atol=1e-12)
        if uniform:
            g = ts
            on = lambda x, m, a=a, b=b: np.asarray(x[a:b], dtype=np.float64)  # noqa: E731
        else:
            g = resample.uniform_grid(ts[0], ts[-1], fs)
            on = lambda x, m, a=a, b=b, ts=ts, g=g: resample.to_grid(ts, x[a:b], g, method=m)  # noqa: E731
        if g.size <= 2 * n_trim + 16:
            skipped.append(d_s)
            continue
        ins = {}
        for s, x in angles.items():
            r = _residual(x[a:b], ts, refs[s])
            ins[f"angle:{s}"] = r if uniform else _angle_on_grid(ts, x[a:b], r, refs[s], g, ch.interpolation)
        ins.update({f"acc:{k}": on(x, "cubic") for k, x in acc.items()})
        if axial_displacement is not None:
            ins["axial"] = on(axial_displacement, "cubic")
        pieces.append(_derive_segment(g, ins, n_trim, fs, kw, refs, base_radii, (zp, zg)))
    if not pieces:
        raise _too_short(segs, dur, max(seg_dur), ch, fs)
    out = {k: np.concatenate([p[k] for p in pieces]) if len(pieces) > 1 else pieces[0][k] for k in pieces[0]}
    lens = [p["time_s"].size for p in pieces]
    te_mean = float(out["te_m"].mean()) if "te_m" in out else 0.0
    axb = None
    if axial_displacement is not None and ("pinion_angle_rad" in out or "gear_angle_rad" in out):
        from rigpipe.derive.finish import AxialBins

        axb = AxialBins((zp, zg))
        axb.add(out["axial_displacement_m"], _pinion_angle(out, zp, zg))
    first = {s: float(out[f"{s}_angle_rad"][0]) for s in ("pinion", "gear") if f"{s}_angle_rad" in out}
    speed_range = ((float(out[f"{ref_shaft}_speed_rpm"].min()), float(out[f"{ref_shaft}_speed_rpm"].max()))
                   if ref_shaft else None)
    seg_angles = {s: [(int(n), float(p[f"{s}_angle_rad"][0]), float(p[f"{s}_angle_rad"][-1]))
                      for n, p in zip(lens, pieces)] for s in first}
    bounds = np.cumsum([0] + lens)
    chunks = ({k: v[a:b] for k, v in out.items()} for a, b in zip(bounds[:-1], bounds[1:]))
    fin = _finish(ch, want, (zp, zg), fs, unsteady, chunks, lens, seg_angles, speed_range, ref_shaft, encoders,
                  base_radii, te_mean, first, axb, nd, nts, sink=None, keep=True)
    out = fin.pop("signals")
    seg_info = {"count": len(segs), "analysed": len(pieces), "analysed_s": float(sum(lens) / fs),
                "lengths_s": [float(n / fs) for n in lens], "too_short": len(skipped),
                "too_short_s": float(sum(skipped)), "trim_s": float(ch.trim_s)}
    if skipped:
        nts.append(f"{len(skipped)} contiguous segment(s) between gaps ({sum(skipped):.4f} s in all) shorter than "
                   f"the chain's {2 * ch.trim_s:.4f} s of filter start-up: left out")
    _not_derived_pairs(angles, base_radii, axial_displacement is not None, nd)
    metrics = _metrics(ch, p_rpm, fin, seg_info, nd, nts, time_origin_ns, extra_metrics)
    return DeriveResult(signals=out, metrics=metrics, spectra=fin["spectra"], chain=ch, not_derived=nd, notes=nts,
                        time_origin_ns=int(time_origin_ns))


def _speed_range(tt, aa, sid, seg_ends, ratio) -> tuple[float, float]:
    """(min, max) rpm of the chunk speeds between successive points ``(tt, aa)`` that lie in the same
    segment (``sid``); the segments' mean speeds when every chunk spans a gap."""
    same = sid[1:] == sid[:-1]
    if same.any():
        w = (np.diff(aa) / np.diff(tt))[same]
    else:
        w = np.array([(a1 - a0) / (t1 - t0) for t0, t1, a0, a1 in seg_ends])
    w = w * 60 / (2 * np.pi) * ratio
    return float(w.min()), float(w.max())


def _resolve_chain(chain, p_rpm, rng_rpm, seg_dur, source_nyquist_hz, fit_to_sources, zp, zg, nts, nd) -> ProcessingChain:
    """The resolved chain for a record: mesh and shaft frequencies from the mean pinion speed, the
    grid rate from the top of the speed range, the trim (spectral: a fraction of the longest
    segment), the spectrum resolution coarsened to fit the longest segment, the cut-off checked
    against every source's Nyquist frequency (with the fix in the message)."""
    if not p_rpm > 0:
        raise InputError(f"pinion speed {p_rpm:.3g} rpm: the shafts do not turn; nothing to derive")
    if chain.averaging != "mean":
        raise InputError(f"averaging: {chain.averaging!r}: Welch averages accumulate block by block over a long "
                         f"record, which only the mean does (averaging = \"mean\")")
    if not chain.trend_interval_s > 0:
        raise InputError(f"trend_interval_s: {chain.trend_interval_s} s must be > 0")
    mesh = met.mesh_frequency(p_rpm, zp)
    shaft_hz = {"pinion": p_rpm / 60.0, "gear": p_rpm / 60.0 * zp / zg}
    mesh_max = met.mesh_frequency(rng_rpm[1], zp) if rng_rpm else mesh
    chain, note = fit_chain(chain, mesh, source_nyquist_hz, fit_to_sources)
    if note:
        nts.append(note)
    ch = chain.resolved(mesh, shaft_hz, mesh_hz_max=mesh_max if mesh_max > mesh * (1 + chain.max_speed_variation) else None)
    fs = ch.rate_hz
    longest = max(seg_dur)
    if ch.trim_s is None:             # spectral: the tapered ends (a fraction of the segment) are invalid
        ch.trim_s = ch.end_taper * longest + 8.0 / ch.cutoff_hz + 64.0 / fs
    usable = longest - 2 * ch.trim_s
    n_usable = int(math.floor(longest * fs)) + 1 - 2 * int(math.ceil(ch.trim_s * fs)) - 1
    if chain.resolution_hz is None and n_usable >= 8 and 1.0 / ch.resolution_hz > n_usable / fs:
        from scipy.fft import prev_fast_len

        fine = ch.resolution_hz
        ch.resolution_hz = fs / max(int(prev_fast_len(n_usable, real=True)), 8)
        nts.append(f"spectrum resolution coarsened from {fine:.4g} Hz to {ch.resolution_hz:.4g} Hz: the "
                   f"{'record' if len(seg_dur) == 1 else 'longest contiguous segment'} holds {usable:.3f} s after "
                   f"trimming; sidebands closer than ~{5 * ch.resolution_hz:.3g} Hz to a harmonic are not resolved")
    for name, nyq in (source_nyquist_hz or {}).items():
        if ch.cutoff_hz >= nyq:
            n_ok = int(math.floor(nyq / ch.mesh_hz - 0.5 - 1e-9))
            if ch.reduced or n_ok < 1:
                hint = (f"these encoders cannot resolve the mesh: a reduced chain gives the speeds, TE and Δẍ of "
                        f"the shaft orders below {reduced_cutoff(nyq):.0f} Hz without mesh harmonics "
                        f"(rigpipe derive STORE --reduced; rigpipe ingest chooses it), or use faster hardware")
            else:
                hint = (f"--harmonics {n_ok} (cut-off {(n_ok + 0.5) * ch.mesh_hz:.1f} Hz) fits, or a cut-off "
                        f"below {nyq:.1f} Hz")
            raise InputError(f"cutoff: {ch.cutoff_hz:.1f} Hz is above the Nyquist frequency {nyq:.1f} Hz of "
                             f"{name} (sampled at {2 * nyq:.1f} Hz); mesh frequency {ch.mesh_hz:.1f} Hz — {hint}")
    if ch.reduced:
        nd["mesh harmonics and sidebands"] = (
            f"reduced chain: the cut-off {ch.cutoff_hz:.1f} Hz is below the mesh frequency {ch.mesh_hz:.1f} Hz "
            f"(the sources are too slow for the mesh); only shaft-order content below the cut-off is derived")
    return ch


def _filter_kw(ch) -> dict:
    return dict(cutoff_hz=ch.cutoff_hz, method=ch.method, transition_hz=ch.transition_hz, ripple_db=ch.ripple_db,
                butter_order=ch.butter_order, savgol_polyorder=ch.savgol_polyorder, end_taper=ch.end_taper)


def _references(angles: dict, i0: int, T: float, p_rpm: float, zp: int, zg: int) -> dict:
    """(Ω rad/s, A rad, T s) per shaft: the mean pinion speed (the gear's at the exact ratio) and each
    angle at sample ``i0`` (time ``T``)."""
    wp = p_rpm * 2 * np.pi / 60.0
    om = {"pinion": wp, "gear": wp * zp / zg}
    return {s: (om[s], float(a[i0]), T) for s, a in angles.items()}


def _residual(x: np.ndarray, t: np.ndarray, ref) -> np.ndarray:
    """``x − A − Ω·(t − T)``: an angle about its reference (elementwise, the same in every block)."""
    om, A, T = ref
    return (np.asarray(x, dtype=np.float64) - A) - om * (t - T)


def _angle_on_grid(t, x, r, ref, g, interpolation: str) -> np.ndarray:
    """The residual ``r`` of the angle ``x`` at times ``t`` on the uniform grid ``g``: the monotone
    cubic of the angle (its slopes from ``x``, Fritsch & Carlson 1980) with the reference ramp taken
    out, as :func:`rigpipe.signal.resample.to_grid` does with the record's own mean slope (cell
    means with droop compensation when the edges are denser than the grid)."""
    if interpolation != "pchip":
        return resample.to_grid(t, r, g, method=interpolation)
    if t.size < 4:
        raise InputError(f"angle: {t.size} samples; need at least 4 to interpolate")
    if g[0] < t[0] - 1e-12 or g[-1] > t[-1] + 1e-12:
        raise InputError(f"angle: grid {g[0]:.6g}..{g[-1]:.6g} s runs outside the data {t[0]:.6g}..{t[-1]:.6g} s")
    rate = (g.size - 1) / (g[-1] - g[0]) if g.size > 1 else 1.0
    q = max(1, int(math.ceil(resample.source_rate(t) / rate - 1e-9)))
    # the residual less its chord (Hermite interpolation reproduces a linear function, so this is
    # exact; it keeps the cell integrals small, whose rounding would otherwise scale with the
    # residual's offset, e.g. after lines estimated over a gap)
    c0 = float(r[0])
    c1 = float((r[-1] - r[0]) / (t[-1] - t[0]))
    y = (r - c0) - c1 * (t - t[0])
    return resample._pchip_blocks(t, x, y, ref[0] + c1, g, rate, q) + (c0 + c1 * (g - t[0]))


def _too_short(segs, dur, longest, ch, fs) -> InputError:
    if len(segs) == 1:
        return InputError(f"record of {dur:.4f} s is too short for the chain: {2 * ch.trim_s:.4f} s of filter "
                          f"start-up is trimmed at {fs:.0f} Hz")
    return InputError(f"no contiguous segment is long enough for the chain: the longest of {len(segs)} holds "
                      f"{longest:.4f} s and {2 * ch.trim_s:.4f} s of filter start-up is trimmed from each "
                      f"at {fs:.0f} Hz ({dur:.4f} s between the gaps in all)")


def _pinion_angle(out: dict, zp: int, zg: int):
    if "pinion_angle_rad" in out:
        return out["pinion_angle_rad"]
    return out["gear_angle_rad"] * zg / zp


def _not_derived_pairs(angles, base_radii, has_axial, nd) -> None:
    if len(angles) == 2 and base_radii is None:
        nd["te_m"] = nd["loa_acceleration_m_s2"] = "no base radii given"
    elif len(angles) < 2:
        missing = [s for s in ("pinion", "gear") if s not in angles]
        why = (f"no {' and no '.join(missing)} encoder: TE = Rbp·φp − Rbg·φg and Δẍ = φ̈p·Rbp − φ̈g·Rbg "
               f"(seed 003) need both shaft angles")
        nd.setdefault("te_m", why)
        nd.setdefault("loa_acceleration_m_s2", why)
    if has_axial and not angles:
        nd["axial_short_m"] = nd["axial_long_m"] = ("no shaft encoder: the short- and long-period parts "
                                                    "(seed 004 §2) are averages over the mesh phase")


def _finish(ch, want, teeth, fs, unsteady, chunks, lens, seg_angles, speed_range, ref, encoders, base_radii,
            te_mean, first, axb, nd, nts, *, sink=None, keep=False, marks=None, scalars=None) -> dict:
    """Whole-record offsets and every metric, spectrum and trend from the blocks' rows in order
    (:mod:`rigpipe.derive.finish`). ``chunks`` yields dicts of columns; ``marks`` (optional) yields per
    chunk (new segment, last of its segment), default: one chunk per segment. ``sink(chunk)`` gets
    each finished chunk (the writer of derived.parquet); ``keep``: return the signals too; ``scalars``:
    {name: (times s, SI values)} of slow sensors for the trends' ``<name>_mean``."""
    from rigpipe.derive.finish import Finisher

    zp, zg = teeth
    fin = Finisher(ch, want, teeth, fs, lens, seg_angles, speed_range, ref, {})
    model = axb.model() if axb is not None else None
    if model is not None and model["why"]:
        nd["axial_long_m"] = model["why"]
    ax2 = {"short": 0.0, "long": 0.0, "resid": 0.0, "n": 0}
    kept: list[dict] = []
    dur = 0.0
    seg_first = None
    marks = iter(marks) if marks is not None else None
    for chunk in chunks:
        new, last = next(marks) if marks is not None else (True, True)
        if "te_m" in chunk:
            chunk["te_m"] = chunk["te_m"] - te_mean
        if "pinion_angle_rad" in chunk:
            chunk["mesh_cycle"] = (chunk["pinion_angle_rad"] - first["pinion"]) * zp / (2 * np.pi)
        elif "gear_angle_rad" in chunk:
            chunk["mesh_cycle"] = (chunk["gear_angle_rad"] - first["gear"]) * zg / (2 * np.pi)
        if model is not None:
            parts = axb.evaluate(model, _pinion_angle(chunk, zp, zg))
            chunk.update(parts)
            dz = chunk["axial_displacement_m"] - model["static"]
            s = parts["axial_short_m"]
            lg = parts.get("axial_long_m")
            ax2["short"] += float((s * s).sum())
            ax2["long"] += float((lg * lg).sum()) if lg is not None else 0.0
            r = dz - (lg if lg is not None else s)
            ax2["resid"] += float((r * r).sum())
            ax2["n"] += s.size
        if new:
            seg_first = float(chunk["time_s"][0])
        if last:
            dur += float(chunk["time_s"][-1]) - seg_first
        fin.feed(chunk, new, last)
        if sink is not None:
            sink(chunk)
        if keep:
            kept.append(chunk)
    speed_info = fin.speed_info()
    stationary = True
    if speed_info:
        stationary = speed_info["variation"] <= ch.max_speed_variation
        if not stationary and unsteady == "error":
            raise InputError(
                f"{ref} speed varies {speed_info['min_rpm']:.1f}–{speed_info['max_rpm']:.1f} rpm "
                f"(±{100 * speed_info['variation']:.1f} %), more than the ±{100 * ch.max_speed_variation:.1f} % a "
                f"stationary spectrum allows; use speed-binned metrics (rigpipe derive STORE --unsteady bin) or "
                f"raise max_speed_variation")
    fin.floors = _closed_form_floors(encoders, base_radii, speed_info, ch) if encoders and base_radii else {}
    sig_metrics, frames = fin.results(stationary, nd, _rows)
    if not stationary:
        nd["amplitude spectrum, PSD, mesh harmonics"] = (
            f"speed varies ±{100 * speed_info['variation']:.1f} % (> ±{100 * ch.max_speed_variation:.1f} %); "
            f"stationary spectra would smear; speed-binned RMS and order spectra given instead")
    axial_info = None
    if model is not None:
        n = max(ax2["n"], 1)
        axial_info = {"static_m": model["static"], "long_period_mesh_cycles": loa.hunting_mesh_cycles(teeth),
                      "short_rms_m": math.sqrt(ax2["short"] / n),
                      "long_rms_m": math.sqrt(ax2["long"] / n) if "axial_long_m" not in nd else None,
                      "residual_rms_m": math.sqrt(ax2["resid"] / n)}
    out = {}
    if keep and kept:
        out = {k: np.concatenate([c[k] for c in kept]) if len(kept) > 1 else kept[0][k] for k in kept[0]}
    return {"signals": out, "spectra": _spectra_frame(frames), "signal_metrics": sig_metrics,
            "speed": speed_info, "stationary": stationary, "axial": axial_info, "duration_s": dur,
            "trends": fin.trend_table(scalars)}


def _metrics(ch, p_rpm, fin, seg_info, nd, nts, time_origin_ns, extra_metrics) -> dict:
    from rigpipe.derive.finish import trends_summary

    return {
        "mesh_frequency_hz": ch.mesh_hz, "shaft_frequency_hz": ch.shaft_hz, "pinion_speed_rpm": p_rpm,
        "speed": fin["speed"], "stationary": fin["stationary"],
        "duration_s": fin["duration_s"], "segments": seg_info,
        "grid_rate_hz": ch.rate_hz, "cutoff_hz": ch.cutoff_hz, "signals": fin["signal_metrics"],
        "axial": fin["axial"], "not_derived": nd, "notes": nts, "processing_chain": ch.to_dict(),
        "time_origin_ns": int(time_origin_ns),
        "trends": trends_summary(fin["trends"], ch.trend_interval_s),
        "reduced": None if not ch.reduced else {
            "cutoff_hz": ch.cutoff_hz, "mesh_frequency_hz": ch.mesh_hz,
            "derived": "shaft speeds, TE and LOA acceleration band-limited to the cut-off; order spectra and TSA",
            "not_derived": "mesh harmonics and their sidebands (above the cut-off)",
            "shaft_orders_below_cutoff": {k: int(ch.cutoff_hz // v) for k, v in ch.shaft_hz.items() if v > 0}},
        **(extra_metrics or {}),
    }


def fit_chain(chain: ProcessingChain, mesh_hz: float, source_nyquist_hz: dict[str, float] | None,
              fit_to_sources: bool) -> tuple[ProcessingChain, str]:
    """The chain fitted to slow sources, and a note saying how: fewer harmonics when the mesh fits
    below the slowest source's Nyquist frequency, else (or when ``chain.reduced``) a reduced
    chain below it. Unchanged when the cut-off is set or nothing asks for a fit."""
    if chain.cutoff_hz is not None or not source_nyquist_hz or not (fit_to_sources or chain.reduced):
        return chain, ""
    slow, nyq = min(source_nyquist_hz.items(), key=lambda kv: kv[1])
    n_fit = int(math.floor(nyq / mesh_hz - 0.5 - 1e-9))
    if chain.reduced or n_fit < 1:
        cut = reduced_cutoff(nyq)
        return dataclasses.replace(chain, reduced=True, cutoff_hz=cut), (
            f"reduced chain: {slow} is sampled at {2 * nyq:.1f} Hz (Nyquist {nyq:.1f} Hz)"
            f"{f', below the mesh frequency {mesh_hz:.1f} Hz' if n_fit < 1 else ''}: speeds, TE and Δẍ are "
            f"derived band-limited to {cut:.1f} Hz (the shaft orders below it), mesh harmonics are not")
    if n_fit < chain.harmonics:
        return dataclasses.replace(chain, harmonics=n_fit), (
            f"harmonics lowered from {chain.harmonics} to {n_fit}: the slowest source is sampled at "
            f"{2 * nyq:.1f} Hz (Nyquist {nyq:.1f} Hz) and the mesh frequency is {mesh_hz:.1f} Hz")
    return chain, ""


def reduced_cutoff(nyquist_hz: float) -> float:
    """Cut-off of a reduced chain: 0.8 × the source's Nyquist frequency (with the chain's transition
    of 0.25 × the cut-off the stopband starts at 0.9 × Nyquist, clear of the folding frequency)."""
    return math.floor(0.8 * nyquist_hz * 10) / 10


def _check_segments(segments, n: int) -> list[tuple[int, int]]:
    """Validate index ranges [start, stop) of contiguous samples: sorted, disjoint, inside 0..n."""
    if not segments:
        return [(0, n)]
    segs = [(int(a), int(b)) for a, b in segments]
    prev = 0
    for i, (a, b) in enumerate(segs):
        if a < prev or b <= a + 1 or b > n:
            raise InputError(f"segments: segment {i} = [{a}, {b}) is not a sorted, disjoint range of ≥ 2 of the "
                             f"{n} samples")
        prev = b
    return segs


def _derive_segment(g, ins, n_trim, fs, kw, refs, base_radii, teeth) -> dict[str, np.ndarray]:
    """The time-domain chain on one contiguous stretch of the grid ``g`` (a segment or a block of
    one): speeds, angular accelerations, TE, Δẍ (seed 003), accelerometers, axial displacement and
    acceleration, each trimmed by ``n_trim`` samples at both ends.

    ``ins`` holds the inputs on ``g``: ``angle:<shaft>`` the residual of the shaft angle about its
    reference ``refs[shaft] = (Ω, A, T)`` (angle = A + Ω·(g − T) + residual), ``acc:<name>``
    accelerations, ``axial`` the axial displacement. Everything is elementwise in ``g`` or a filter
    over the residuals, so a block gives the segment's values in its interior."""
    zp, zg = teeth
    sl = slice(n_trim, g.size - n_trim)
    out: dict[str, np.ndarray] = {"time_s": g[sl]}
    res, alpha = {}, {}
    for shaft in ("pinion", "gear"):
        r = ins.get(f"angle:{shaft}")
        if r is None:
            continue
        om, A, T = refs[shaft]
        res[shaft] = r
        # the derivatives of r less its chord over the stretch (the same in exact arithmetic; the FFT
        # convolution's rounding scales with the input's size, e.g. a drift of the reference)
        i = r.size // 2
        c1 = float((r[-1] - r[0]) / (g[-1] - g[0]))
        dr = (r - float(r[i])) - c1 * (g - g[i])
        speed = dif.derivative(dr, fs, 1, **kw) + (om + c1)
        alpha[shaft] = dif.derivative(dr, fs, 2, **kw)
        out[f"{shaft}_angle_rad"] = (A + om * (g[sl] - T)) + r[sl]
        out[f"{shaft}_speed_rpm"] = speed[sl] * 60 / (2 * np.pi)
        out[f"{shaft}_angular_acceleration_rad_s2"] = alpha[shaft][sl]
    if len(res) == 2 and base_radii is not None:
        rbp, rbg = base_radii
        # TE about the references (A_p, A_g at T): Rbp·(r_p + Ω_p(t−T)) − Rbg'·(r_g + Ω_g(t−T)) with
        # Rbg' = Rbp·z_g/z_p (loa.transmission_error), the ramps' difference kept apart (≈ 0)
        te = loa.transmission_error(res["pinion"], res["gear"], rbp, rbg, (zp, zg), ref=(0.0, 0.0), remove_mean=False)
        ramp = rbp * refs["pinion"][0] - rbp * zg / zp * refs["gear"][0]
        if ramp:
            te = te + ramp * (g - refs["pinion"][2])
        out["te_m"] = dif.derivative(te, fs, 0, **kw)[sl]
        out["loa_acceleration_m_s2"] = loa.loa_acceleration(alpha["pinion"], alpha["gear"], rbp, rbg)[sl]
    for key, x in ins.items():
        if key.startswith("acc:"):
            out[f"{key[4:]}_m_s2"] = dif.derivative(x, fs, 0, **kw)[sl]
    if "axial" in ins:
        z = dif.derivative(ins["axial"], fs, 0, **kw)
        out["axial_displacement_m"] = z[sl]
        out["axial_acceleration_m_s2"] = dif.derivative(z, fs, 2, **kw)[sl]
    return out


def _rows(name, kind, x, v, xu, u):
    return (name, kind, xu, u, np.asarray(x, dtype=np.float64), np.asarray(v, dtype=np.float64))


def _spectra_frame(parts):
    """Long table (signal, kind, x, value, x_unit, unit) with categorical label columns
    (built once from codes: the labels repeat over thousands of rows)."""
    import pandas as pd

    lengths = np.array([p[4].size for p in parts], dtype=np.int64)
    cols = {}
    for i, key in enumerate(("signal", "kind", "x_unit", "unit")):
        labels = [p[i] for p in parts]
        cats = sorted(set(labels))
        codes = np.repeat(np.array([cats.index(lb) for lb in labels], dtype=np.int32), lengths) \
            if parts else np.zeros(0, np.int32)
        cols[key] = pd.Categorical.from_codes(codes, cats)
    x = np.concatenate([p[4] for p in parts]) if parts else np.zeros(0)
    v = np.concatenate([p[5] for p in parts]) if parts else np.zeros(0)
    return pd.DataFrame({"signal": cols["signal"], "kind": cols["kind"], "x": x, "value": v,
                         "x_unit": cols["x_unit"], "unit": cols["unit"]})


def _closed_form_floors(encoders, base_radii, speed_info, ch) -> dict:
    """Closed-form TE and LOA noise floors (encoder-noise note) when both encoders are known."""
    if set(encoders) != {"pinion", "gear"} or not speed_info:
        return {}
    wp = 2 * np.pi * ch.shaft_hz["pinion"]
    omega = {"pinion": wp, "gear": wp * ch.shaft_hz["gear"] / ch.shaft_hz["pinion"]}
    te2 = a2 = 0.0
    for i, shaft in enumerate(("pinion", "gear")):
        e = encoders[shaft]
        if e.get("type") == "edges":
            s = noise.edge_angle_sigma(omega[shaft], e["counter_clock_hz"])
            rate = e["lines"] * omega[shaft] / (2 * np.pi)
        else:
            s = noise.count_angle_sigma(e["counts_per_rev"])
            rate = e["rate_hz"]
        te2 += noise.white_angle_floor(base_radii[i], s, rate, ch.cutoff_hz, 0) ** 2
        a2 += noise.white_angle_floor(base_radii[i], s, rate, ch.cutoff_hz, 2) ** 2
    return {"te_m": math.sqrt(te2), "loa_acceleration_m_s2": math.sqrt(a2)}


# --------------------------------------------------------------------------- from a store
def base_radii(spec) -> tuple[float, float]:
    """Base radii (Rbp, Rbg) of a pair, from :mod:`rigpipe.gears.geometry` (ISO 21771:2007 eq. (14))."""
    from rigpipe.gears.geometry import PairGeometry

    g = PairGeometry.from_spec(spec)
    return float(g.rb[0]), float(g.rb[1])


#: fewest samples of a channel derive can use (a cubic through 4 points; 2 edges for a speed)
MIN_SAMPLES = 4
#: default block length (s of grid samples); a block also holds 2·n_trim of filter start-up
BLOCK_S = 4.0
#: a DeriveResult keeps the derived signals in memory only up to this many grid samples (longer
#: records: ``signals`` is empty and derived.parquet on disk is the only copy)
KEEP_SIGNALS_SAMPLES = 1_000_000


def _count_enough(store, sensor) -> int:
    """The channel's row count, or an InputError naming the rig sensor and its sample count when it
    has too few (e.g. a CAN sensor whose frames are on another bus: none decoded)."""
    from rigpipe.derive.blocks import _pf

    n = int(_pf(store, sensor.name).metadata.num_rows)
    if n < MIN_SAMPLES:
        src = sensor.source
        where = (f" (CAN {src.can_signal}{f' on bus {src.bus}' if src.bus is not None else ''})" if src.is_can
                 else f" (topic {src.topic})" if src.topic else "")
        raise InputError(f"{store.path}: rig sensor {sensor.name}{where}: {n} sample(s) in the recording; derive "
                         f"needs at least {MIN_SAMPLES} (check the sensor's topic / CAN id and bus in the rig "
                         f"description)")
    return n


def _encoder_prep(store, sensor, origin_ns: int):
    """How to read an encoder channel (edges or positions) and its closed-form noise description."""
    from rigpipe.derive.blocks import Prep, _pf

    name = sensor.name
    _count_enough(store, sensor)
    e = store.meta(name)
    meta = dict(e.get("meta") or {})
    cal = sensor.calibration
    cols = _pf(store, name).schema_arrow.names
    if "tick" in cols:
        lines = int(meta.get("lines_per_rev") or cal.lines_per_rev or 0)
        fc = float(meta.get("counter_clock_hz") or cal.counter_clock_hz or 0)
        if lines <= 0:
            raise InputError(f"{name}: lines_per_rev must be > 0 (got {lines})")
        if not fc > 0:
            raise InputError(f"{name}: counter_clock_hz must be > 0 (got {fc})")
        p = Prep(name, "edges", ["time_ns", "tick"] + (["edge_index"] if "edge_index" in cols else []),
                 lines=lines, fc=fc, has_index="edge_index" in cols, origin=origin_ns)
        return p, {"type": "edges", "lines": lines, "counter_clock_hz": fc}
    if "angle_rad" in cols:
        return Prep(name, "position", ["time_ns", "angle_rad"], origin=origin_ns,
                    nominal_hz=meta.get("nominal_rate_hz")), None
    if "count" in cols:
        cpr = int(meta.get("lines_per_rev") or cal.lines_per_rev or meta.get("counter_range") or cal.counter_range or 0)
        if cpr <= 0:
            raise InputError(f"{name}: position counts need lines_per_rev (counts per revolution)")
        p = Prep(name, "position", ["time_ns", "count"], cpr=cpr,
                 modulus=int(meta.get("counter_range") or cal.counter_range or cpr), origin=origin_ns,
                 nominal_hz=meta.get("nominal_rate_hz"))
        return p, {"type": "position", "counts_per_rev": cpr}
    raise InputError(f"{name}: encoder channel of kind {e.get('kind', '')!r} has neither tick, count nor angle_rad")


def _sampled_prep(store, sensor, origin_ns: int, project=None):
    from rigpipe.derive.blocks import Prep, _pf

    _count_enough(store, sensor)
    cols = _pf(store, sensor.name).schema_arrow.names
    gain, bias, _ = sensor.calibration.to_si(sensor.kind)
    if "value" in cols:
        use = ["time_ns", "value"]
    elif all(k in cols for k in ("x", "y", "z")):
        use = ["time_ns", "x", "y", "z"]
    else:
        raise InputError(f"{sensor.name}: no value column (value or x, y, z)")
    nominal = (store.meta(sensor.name).get("meta") or {}).get("nominal_rate_hz")
    return Prep(sensor.name, "sampled", use, gain=gain, bias=bias, axis=sensor.calibration.axis, project=project,
                origin=origin_ns, nominal_hz=nominal)


def _angle_at(checks, tq):
    """Angle at times ``tq`` from the scan's checkpoints (linear between them)."""
    c = np.asarray(checks, dtype=np.float64)
    return np.interp(tq, c[:, 0], c[:, 1])


def _range_segments(seg_t, start_s, stop_s, span, store_path):
    """The contiguous segments inside [start_s, stop_s] (s since the recording start); one-line
    InputError naming the record's span when the range is empty or outside it."""
    if start_s is None and stop_s is None:
        return seg_t
    lo = -math.inf if start_s is None else float(start_s)
    hi = math.inf if stop_s is None else float(stop_s)
    where = f"the record spans {span[0]:.3f}..{span[1]:.3f} s from its start"
    if not (math.isfinite(lo) or lo == -math.inf) or not (math.isfinite(hi) or hi == math.inf):
        raise InputError(f"{store_path}: --from/--to must be finite numbers of seconds ({where})")
    if hi <= lo:
        raise InputError(f"{store_path}: --from {lo:g} s is not before --to {hi:g} s ({where})")
    if lo >= span[1] or hi <= span[0]:
        raise InputError(f"{store_path}: the range {lo:g}..{hi:g} s lies outside the record ({where})")
    out = [(max(a, lo), min(b, hi)) for a, b in seg_t if min(b, hi) > max(a, lo)]
    if not out:
        raise InputError(f"{store_path}: the range {lo:g}..{hi:g} s holds no part of the record where every "
                         f"channel has data ({where})")
    return out


def derive_store(store_path: str | Path, *, unsteady: str = "error", progress: Callable[[str], None] | None = None,
                 write: bool = True, fit_to_sources: bool = False, start_s: float | None = None,
                 stop_s: float | None = None, workers: int | None = 1, scheduler: str | None = None,
                 executor=None, block_s: float | list[float] = BLOCK_S, **settings) -> DeriveResult:
    """Derive TE, LOA acceleration, axial displacement, metrics, spectra and trends of a store, block
    by block (memory bounded by the block, not the record: ``docs/block-derive.md``).

    Parameters
    ----------
    store_path : path of a ``<stem>.rigpipe`` store
    unsteady : ``"error"`` or ``"bin"`` (see :func:`apply_chain`)
    progress : callable(stage), optional
    write : write ``derived.parquet``, ``metrics.json``, ``spectra.parquet``, ``trends.parquet`` and the
        manifest's ``processing_chain`` (atomically: temporary files, then renames)
    start_s, stop_s : analyse only this time range, s since the recording start (``time_origin_ns``);
        the calibration (graduation correction, counter-clock offset) still uses the whole record
    workers : block processes (1: in this process; None: one per core); ``scheduler``: a dask
        scheduler address instead; ``executor``: an executor object (:mod:`rigpipe.executor`)
    block_s : block length in s of grid samples (a list: cycled, for tests of uneven blocks)
    **settings : :class:`ProcessingChain` fields (``harmonics``, ``cutoff_hz``,
        ``rate_hz``, ``method``, ``graduation_correction``, ``resolution_hz``, ...)

    Returns
    -------
    DeriveResult (``signals`` empty for a record of more than :data:`KEEP_SIGNALS_SAMPLES` grid
    samples: read derived.parquet)
    """
    from rigpipe.derive import blocks as blk
    from rigpipe.derive.finish import AxialBins
    from rigpipe.store import Store

    if unsteady not in UNSTEADY_CHOICES:
        raise InputError(f"unsteady: {unsteady!r} is not one of {', '.join(UNSTEADY_CHOICES)}")
    chain = ProcessingChain.from_settings(**settings)
    st = Store.open(store_path)
    rig = st.rig
    zp, zg = (int(v) for v in rig.gear_pair.teeth)
    say = progress or (lambda s: None)
    notes: list[str] = []
    nd: dict[str, str] = {}
    grad: dict[str, Any] = {}
    present = set(st.channel_names)
    origin = st.time_origin_ns            # int64 ns; every float time below is relative to it
    preps: dict[str, Any] = {}            # source key -> Prep
    encs: dict[str, dict] = {}
    nyq: dict[str, float] = {}
    say("encoders")
    for shaft, z in (("pinion", zp), ("gear", zg)):
        s = rig.encoder(shaft)
        if s is None or s.name not in present:
            nd[f"{shaft}_speed_rpm"] = (f"no {shaft} encoder in the "
                                        f"{'rig description' if s is None else 'recording'}")
            continue
        p, desc = _encoder_prep(st, s, origin)
        blk.scan(st, p, teeth=z, chain=chain, notes=notes, grad=grad, shaft=shaft)
        preps[f"angle:{shaft}"] = p
        if p.kind == "position":
            rate = 1.0 / p.step
            nyq[s.name] = rate / 2.0
            if desc:
                desc["rate_hz"] = rate
        if desc:
            encs[shaft] = desc
    say("sampled channels")
    unknown_dirs = []
    has_axial = False
    for s in rig.sensors:
        if s.name not in present or s.kind not in ("accelerometer", "displacement"):
            continue
        if s.kind == "accelerometer":
            base = _sampled_prep(st, s, origin)
            blk.scan(st, base)
            nyq[s.name] = 0.5 / base.step
            if len(base.columns) == 4 and base.axis not in ("x", "y", "z"):
                base.project = 1.0
                preps[f"acc:{s.name}_loa"] = base
                continue
            preps[f"acc:{s.name}"] = base
            c = _loa_factor(s.direction)
            if c is not None and not (isinstance(s.direction, str) and s.direction.lower() == "loa"):
                pl = _sampled_prep(st, s, origin, project=c)
                pl.step, pl.gaps, pl.t_first, pl.t_last, pl.n = base.step, base.gaps, base.t_first, base.t_last, base.n
                preps[f"acc:{s.name}_loa"] = pl
            elif c is None:
                unknown_dirs.append(s.name)
        elif not has_axial and (s.direction in (None, "axial", "z") or s.kind == "displacement"):
            p = _sampled_prep(st, s, origin)
            blk.scan(st, p)
            nyq[s.name] = 0.5 / p.step
            preps["axial"] = p
            has_axial = True
    if unknown_dirs:
        nd["accelerometer projection onto the line of action"] = (
            f"{', '.join(unknown_dirs)}: direction not given, named without a fixed vector (radial, tangential), or perpendicular to the line of action")
    if not preps:
        raise InputError(f"{store_path}: no encoder, accelerometer or displacement channel to derive from")
    spans = {p.name: (p.t_first, p.t_last) for p in preps.values()}
    t0, t1 = resample.common_span(spans)
    say("plan")
    angles = [s for s in ("pinion", "gear") if f"angle:{s}" in preps]
    # speed: from the scan's angle checkpoints (exact edge angles across gaps); grid rate from it
    chan = {p.name: p for p in preps.values()}

    def segs_for(fs_):
        chan_spans, per_channel = {}, {}
        for c, p in chan.items():
            hole = [(a, b) for a, b in p.gaps if b - a > 1.0 / fs_]
            edges = [p.t_first] + [x for h in hole for x in h] + [p.t_last]
            chan_spans[c] = [(edges[2 * i], edges[2 * i + 1]) for i in range(len(hole) + 1)]
            per_channel[c] = {"gaps": len(hole), "total_s": float(sum(b - a for a, b in hole))}
        return resample.intersect_spans([chan_spans[c] for c in sorted(chan_spans)]), per_channel

    # a first grid rate from the nominal speed range bounds which holes count as gaps (> one grid period)
    def mean_rpm(segs):
        if not angles:
            return float(rig.operating_point.pinion_speed_rpm or 0.0), None
        sh = angles[0]
        ck = preps[f"angle:{sh}"].checks
        ratio = 1.0 if sh == "pinion" else zg / zp
        da = sum(float(np.diff(_angle_at(ck, [a, b]))[0]) for a, b in segs)
        dur_ = sum(b - a for a, b in segs)
        tq = np.linspace(segs[0][0], segs[-1][1], 21)
        aq = _angle_at(ck, tq)
        sid = np.array([next((i for i, (a, b) in enumerate(segs) if a - 1e-9 <= x <= b + 1e-9), -1 - k)
                        for k, x in enumerate(tq)])
        ends = [(a, b, *_angle_at(ck, [a, b])) for a, b in segs]
        return da / dur_ * 60 / (2 * np.pi) * ratio, _speed_range(tq, aq, sid, ends, ratio)

    seg0, _ = segs_for(math.inf)
    if not seg0:
        raise InputError(f"{store_path}: the channels' contiguous runs never overlap in time")
    p_rpm, rng = mean_rpm(seg0)
    if not angles and not p_rpm:
        raise InputError("no shaft encoder and no nominal speed: cannot set the mesh frequency")
    if not angles:
        notes.append(f"no shaft encoder: mesh frequency from the rig's nominal speed {p_rpm:.1f} rpm")
    chain, note = fit_chain(chain, met.mesh_frequency(p_rpm, zp), nyq, fit_to_sources)
    if note:
        notes.append(note)
    fs = float(chain.rate_hz or _resolve_chain(chain, p_rpm, rng, [t1 - t0], None, False, zp, zg, [], {}).rate_hz)
    seg_all, per_channel = segs_for(fs)
    if not seg_all:
        desc = ", ".join(f"{c} {v['gaps']} gap(s)" for c, v in per_channel.items())
        raise InputError(f"{store_path}: the channels' contiguous runs between gaps never overlap in time ({desc})")
    seg_t = _range_segments(seg_all, start_s, stop_s, (t0, t1), store_path)
    p_rpm, rng = mean_rpm(seg_t)
    g0 = seg_t[0][0]
    lattice = [(int(math.ceil((a - g0) * fs - 1e-9)), int(math.floor((b - g0) * fs + 1e-9))) for a, b in seg_t]
    lattice = [(k0, k1) for k0, k1 in lattice if k1 > k0]
    seg_dur = [(k1 - k0) / fs for k0, k1 in lattice]
    ch = _resolve_chain(dataclasses.replace(chain, rate_hz=fs), p_rpm, rng, seg_dur, nyq, fit_to_sources, zp, zg,
                        notes, nd)
    n_trim = int(math.ceil(ch.trim_s * fs))
    T = g0
    wp = p_rpm * 2 * np.pi / 60.0
    om = {"pinion": wp, "gear": wp * zp / zg}
    refs = {s: (om[s], float(_angle_at(preps[f"angle:{s}"].checks, [T])[0]), T) for s in angles}
    try:
        rb = base_radii(rig.gear_pair)
    except InputError as exc:
        rb = None
        notes.append(f"base radii unavailable: {exc}")
    # ---- blocks: each segment's output samples (lattice k0 + n_trim .. k1 − n_trim) in blocks
    sizes = list(block_s) if isinstance(block_s, (list, tuple)) else [block_s]
    if not all(float(b) > 0 for b in sizes):
        raise InputError(f"block_s: {block_s} must be > 0 s")
    plan = []                                         # (segment, b0, b1) lattice indices of the interior
    skipped = []
    for si, (k0, k1) in enumerate(lattice):
        o0, o1 = k0 + n_trim, k1 - n_trim + 1
        if (k1 - k0 + 1) <= 2 * n_trim + 16:
            skipped.append((k1 - k0) / fs)
            continue
        b0 = o0
        while b0 < o1:
            B = max(int(round(float(sizes[len(plan) % len(sizes)]) * fs)), 16)
            b1 = o1 if o1 - (b0 + B) < 16 else b0 + B
            plan.append((si, b0, b1))
            b0 = b1
    if not plan:
        dur = sum(seg_dur)
        raise _too_short(lattice, dur, max(seg_dur), ch, fs)
    say(f"blocks ({len(plan)})")
    kw = _filter_kw(ch)
    task = _BlockTask(g0=g0, fs=fs, n_trim=n_trim, kw=kw, refs=refs, base_radii=rb, teeth=(zp, zg),
                      interpolation=ch.interpolation, steps={k: p.step for k, p in preps.items()},
                      names={k: p.name for k, p in preps.items()})
    cursors = {k: blk.Cursor(st, p) for k, p in preps.items()}
    ex = executor
    own = False
    if ex is None:
        from rigpipe.executor import make_executor

        ex = make_executor(scheduler, workers)
        own = scheduler is not None
    wave = max(1, 2 * int(getattr(ex, "workers", 1)))
    import pyarrow as pa
    import pyarrow.parquet as pq

    import tempfile

    from rigpipe.fsutil import output_errors, temp_prefix

    tmp_dir = st.path
    tmps: list[Path] = []              # one temporary file per block (removed as the finish pass reads it)
    n_rows_est = sum(b1 - b0 for _, b0, b1 in plan)
    def disk():                        # a full disk: one line naming the space needed
        return output_errors(st.file("derived.parquet"), 8 * 20 * n_rows_est)

    try:
        stats = []
        axb = AxialBins((zp, zg)) if has_axial and angles else None
        with disk():
            for w0 in range(0, len(plan), wave):
                items = []
                for si, b0, b1 in plan[w0:w0 + wave]:
                    lo_k, hi_k = b0 - n_trim, b1 + n_trim           # the block's grid: lattice lo_k .. hi_k - 1
                    glo, ghi = g0 + lo_k / fs, g0 + (hi_k - 1) / fs
                    data = {}
                    for k, c in cursors.items():
                        m = 4.0 / fs + 8 * preps[k].step          # the interpolants' support beyond the grid
                        data[k] = c.window(glo - m, ghi + m, max(resample.GAP_FACTOR * preps[k].step, 1.0 / fs))
                    items.append((lo_k, hi_k, data))
                for r in ex.map(task, items):
                    out, bst = r
                    if axb is not None:
                        axb.merge(bst.pop("axial"))
                    stats.append(bst)
                    fd, name = tempfile.mkstemp(prefix=temp_prefix("derived.parquet") + f"block{len(tmps)}-",
                                                suffix=".parquet", dir=tmp_dir)
                    os.close(fd)
                    tmps.append(Path(name))
                    pq.write_table(pa.table(out), name, compression=None, use_dictionary=False,
                                   write_statistics=False)
                say(f"blocks {min(w0 + wave, len(plan))}/{len(plan)}")
    except BaseException:
        for p in tmps:
            p.unlink(missing_ok=True)
        raise
    finally:
        if own and hasattr(ex, "close"):
            ex.close()
    # ---- whole-record numbers from the blocks' stats
    segs_used = sorted({si for si, _, _ in plan})
    lens = [sum(b1 - b0 for s2, b0, b1 in plan if s2 == si) for si in segs_used]
    n_total = int(sum(lens))
    te_mean = (sum(s["te_sum"] for s in stats) / n_total) if stats and "te_sum" in stats[0] else 0.0
    first = dict(stats[0]["first"])
    ref_shaft = "pinion" if "pinion" in first else "gear" if "gear" in first else None
    speed_range = ((min(s["speed_min"] for s in stats), max(s["speed_max"] for s in stats)) if ref_shaft else None)
    seg_angles = {}
    for sh in first:
        rows = []
        for si in segs_used:
            bs = [s for (s2, _, _), s in zip(plan, stats) if s2 == si]
            rows.append((sum(s["n"] for s in bs), bs[0]["first"][sh], bs[-1]["last"][sh]))
        seg_angles[sh] = rows
    marks = []
    for i, (si, _, _) in enumerate(plan):
        marks.append((i == 0 or plan[i - 1][0] != si, i == len(plan) - 1 or plan[i + 1][0] != si))
    keep = n_total <= KEEP_SIGNALS_SAMPLES
    say("metrics")
    md = {b"rigpipe": json.dumps({"processing_chain": ch.to_dict()}, default=str).encode(),
          b"time_origin_ns": str(int(origin)).encode()}
    fd, tmp2 = tempfile.mkstemp(prefix=temp_prefix("derived.parquet"), suffix=".parquet", dir=tmp_dir)
    os.close(fd)
    tmps.append(Path(tmp2))
    w2 = {"w": None}

    def sink(chunk):
        tab = pa.table(chunk)
        if w2["w"] is None:
            w2["w"] = pq.ParquetWriter(tmp2, tab.schema.with_metadata(md), compression=None, use_dictionary=False,
                                       write_statistics=["time_s"])
        w2["w"].write_table(tab.replace_schema_metadata(md))

    def chunks():
        for p in list(tmps[:-1]):              # the block files (the last entry is the output)
            t_ = pq.read_table(p)
            p.unlink()
            yield {c: t_.column(c).to_numpy() for c in t_.column_names}

    try:
        with disk():
            fin = _finish(ch, OUTPUTS, (zp, zg), fs, unsteady, chunks(), lens, seg_angles, speed_range, ref_shaft, encs,
                          rb, te_mean, first, axb, nd, notes, sink=sink, keep=keep, marks=marks,
                          scalars=_scalar_series(st, origin))
            if w2["w"] is not None:
                w2["w"].close()
        trends = fin["trends"]
        from rigpipe.derive.finish import trends_summary

        seg_info = {"count": len(seg_t), "analysed": len(lens), "analysed_s": float(n_total / fs),
                    "lengths_s": [float(n / fs) for n in lens], "too_short": len(skipped),
                    "too_short_s": float(sum(skipped)), "trim_s": float(ch.trim_s)}
        if skipped:
            notes.append(f"{len(skipped)} contiguous segment(s) between gaps ({sum(skipped):.4f} s in all) shorter "
                         f"than the chain's {2 * ch.trim_s:.4f} s of filter start-up: left out")
        _not_derived_pairs({s: None for s in angles}, rb, has_axial, nd)
        rng_desc = None if start_s is None and stop_s is None else {
            "from_s": start_s, "to_s": stop_s, "analysed_from_s": float(seg_t[0][0]),
            "analysed_to_s": float(seg_t[-1][1])}
        extra = {"graduation_correction": grad, "base_radii_m": list(rb) if rb else None,
                 "scalars": _scalars.summarise(st), "store": str(Path(store_path)), "time_range": rng_desc,
                 "blocks": {"count": len(plan), "block_s": sizes if len(sizes) > 1 else sizes[0],
                            "workers": int(getattr(ex, "workers", 1))}}
        metrics = _metrics(ch, p_rpm, fin, seg_info, nd, notes, origin, extra)
        metrics["trends"] = trends_summary(trends, ch.trend_interval_s)
        res = DeriveResult(signals=fin["signals"], metrics=metrics, spectra=fin["spectra"], chain=ch,
                           not_derived=nd, notes=notes, time_origin_ns=int(origin))
        if not keep:
            res.notes.append(f"derived signals ({n_total} grid samples) are in derived.parquet only; "
                             f"the result holds none in memory")
        span_r = (t0, t1) if rng_desc is None else (max(t0, seg_t[0][0]), min(t1, seg_t[-1][1]))
        gaps = _gap_summary(seg_t if rng_desc else seg_all, span_r, per_channel, metrics["segments"])
        res.metrics["gaps"] = gaps
        if gaps["count"]:
            res.notes.append(gap_line(gaps))
        if not res.metrics.get("stationary", True):     # run-up / run-down: order cuts, resonances
            from rigpipe.runup import attach, tracked_signals

            sig = res.signals
            if not sig:                                   # a long record: the tracked columns from the disk
                names = pq.read_schema(tmp2).names
                want = ["time_s"] + [c for c in ("pinion_angle_rad", "gear_angle_rad") if c in names]
                want += tracked_signals(dict.fromkeys(names))
                t_ = pq.read_table(tmp2, columns=want)
                sig = {c: t_.column(c).to_numpy() for c in want}
            attach(res, teeth=(zp, zg), signals=sig)
        if write:
            say("write")
            write_outputs(st, res, derived_tmp=Path(tmp2), trends=trends, time_range=rng_desc)
    finally:
        for p in tmps:
            p.unlink(missing_ok=True)
    return res


def _loa_factor(direction) -> float | None:
    """d·ŷ of a single-axis accelerometer's direction (None: unknown or perpendicular), as
    :func:`rigpipe.signal.loa.project_onto_loa`."""
    d = loa.direction_unit(direction)
    if d is None:
        return None
    c = float(d @ loa.LOA_UNIT)
    return None if abs(c) < 1e-9 else c


def _scalar_series(st, origin) -> dict:
    """(times s, SI values) of the slow scalar channels (temperatures, torque...) for the trends."""
    out = {}
    present = set(st.channel_names)
    for s in _scalars.scalar_sensors(st.rig):
        if s.name in present:
            t, v, ok, _ = _scalars.calibrated(st, s)
            out[s.name] = (resample.seconds_since(t[ok], origin), v[ok])
    return out


@dataclass
class _BlockTask:
    """One block of the time-domain chain (picklable for the executor's processes)."""

    g0: float
    fs: float
    n_trim: int
    kw: dict
    refs: dict
    base_radii: Any
    teeth: tuple
    interpolation: str
    steps: dict
    names: dict

    def __call__(self, item):
        from rigpipe.derive.finish import AxialBins

        lo_k, hi_k, data = item
        g = self.g0 + np.arange(lo_k, hi_k, dtype=np.float64) / self.fs
        ins = {}
        for key, (t, x) in data.items():
            met.check_finite(x, self.names[key], t)
            if key.startswith("angle:"):
                ref = self.refs[key[6:]]
                r = _residual(x, t, ref)
                ins[key] = _angle_on_grid(t, x, r, ref, g, self.interpolation)
            else:
                ins[key] = resample.to_grid(t, x, g, method="cubic", name=self.names[key])
        out = _derive_segment(g, ins, self.n_trim, self.fs, self.kw, self.refs, self.base_radii, self.teeth)
        zp, zg = self.teeth
        st: dict[str, Any] = {"n": int(out["time_s"].size)}
        if "te_m" in out:
            st["te_sum"] = float(out["te_m"].sum())
        st["first"] = {s: float(out[f"{s}_angle_rad"][0]) for s in ("pinion", "gear") if f"{s}_angle_rad" in out}
        st["last"] = {s: float(out[f"{s}_angle_rad"][-1]) for s in ("pinion", "gear") if f"{s}_angle_rad" in out}
        ref = "pinion" if "pinion_speed_rpm" in out else "gear" if "gear_speed_rpm" in out else None
        if ref:
            st["speed_min"] = float(out[f"{ref}_speed_rpm"].min())
            st["speed_max"] = float(out[f"{ref}_speed_rpm"].max())
        if "axial_displacement_m" in out and st["first"]:
            ax = AxialBins(self.teeth)
            ax.add(out["axial_displacement_m"], _pinion_angle(out, zp, zg))
            st["axial"] = ax
        return out, st


def _gap_summary(seg_t, span, per_channel, seg_info) -> dict:
    """How many gaps the record has (where some channel has none of its samples), how long
    they are, and what share of the record the chain could not analyse because of them (the
    gaps, the filter start-up trimmed at each side of each, and segments too short): beyond the
    two ends a gap-free record loses too."""
    total = float(span[1] - span[0])
    covered = float(sum(b - a for a, b in seg_t))
    excluded = max(total - seg_info["analysed_s"] - 2.0 * seg_info["trim_s"], 0.0)
    return {"count": max(len(seg_t) - 1, 0) + int(seg_t[0][0] > span[0]) + int(seg_t[-1][1] < span[1]),
            "total_s": max(total - covered, 0.0), "excluded_s": excluded,
            "excluded_share": excluded / total if total > 0 else 0.0, "segments": seg_info["analysed"],
            "record_s": total, "channels": {c: v for c, v in per_channel.items() if v["gaps"]}}


def gap_line(gaps: dict) -> str:
    """One line for the CLI and the notes: the gaps, their length, the share excluded."""
    chans = ", ".join(f"{c} {v['gaps']}" for c, v in gaps.get("channels", {}).items())
    return (f"{gaps['count']} gap(s) in the record ({gaps['total_s']:.4f} s in all{'; ' + chans if chans else ''}): "
            f"{gaps['segments']} contiguous segment(s) derived separately, {100 * gaps['excluded_share']:.1f} % of "
            f"the {gaps['record_s']:.3f} s record excluded (gaps and the filter length at each side)")


def write_outputs(st, res: DeriveResult, *, derived_tmp: Path | None = None, trends: dict | None = None,
                  time_range: dict | None = None) -> None:
    """Write derived.parquet, metrics.json, spectra.parquet, trends.parquet atomically and record the chain.

    One store stage (``derive``, :meth:`rigpipe.store.Store.writing_stage`): under the store's
    lock, the manifest's ``stages.derive`` is recorded last; a failure removes the files and
    records why (a full disk is an InputError naming the space needed). ``derived_tmp``: a
    derived.parquet already written block by block beside the store's files (renamed into place);
    otherwise ``res.signals`` is written."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    from rigpipe.fsutil import atomic_path, atomic_write_text, test_kill_point
    from rigpipe.store import _dumps

    def _atomic_parquet(table, path: Path):
        with atomic_path(path) as tmp:
            pq.write_table(table, tmp, compression=None, use_dictionary=False, write_statistics=False)
            test_kill_point("derive")

    chain = res.chain.to_dict()
    md = {b"rigpipe": json.dumps({"processing_chain": chain}, default=str).encode(),
          b"time_origin_ns": str(int(res.time_origin_ns)).encode()}
    spec = pa.Table.from_pandas(res.spectra, preserve_index=False)
    tr = pa.table({k: np.asarray(v) for k, v in (trends or {"time_s": np.zeros(0)}).items()}).replace_schema_metadata(md)
    metrics = _dumps(_finite(res.metrics))
    if derived_tmp is None:
        tab = pa.table({k: np.asarray(v) for k, v in res.signals.items()}).replace_schema_metadata(md)
        names = [k for k in res.signals if k != "time_s"]
        needed = _plain_bytes(tab)
    else:
        tab = None
        names = [n for n in pq.read_schema(derived_tmp).names if n != "time_s"]
        needed = 0                                  # already on the disk
    needed += _plain_bytes(spec) + _plain_bytes(tr) + len(metrics)   # for the message of a full disk
    with st.writing_stage("derive", chain, needed_bytes=needed, drop=("processing_chain", "derived")) as entries:
        if tab is not None:
            _atomic_parquet(tab, st.file("derived.parquet"))
        else:
            test_kill_point("derive")
            os.replace(derived_tmp, st.file("derived.parquet"))
        _atomic_parquet(spec, st.file("spectra.parquet"))
        _atomic_parquet(tr, st.file("trends.parquet"))
        atomic_write_text(st.file("metrics.json"), metrics)
        from rigpipe.runup import write_tables

        extra = write_tables(st, res, _atomic_parquet)     # runup.parquet, waterfall.parquet (or stale ones removed)
        entries.update(processing_chain=chain,
                       derived={"files": ["derived.parquet", "metrics.json", "spectra.parquet", "trends.parquet",
                                          *extra],
                                "time_origin_ns": int(res.time_origin_ns), "gaps": res.metrics.get("gaps"),
                                "signals": names, "time_range": time_range,
                                "not_derived": res.not_derived, "notes": res.notes})


def _plain_bytes(table) -> int:
    """About the size of ``table`` written without compression or dictionaries (as write_outputs does):
    a dictionary column costs, per row, its value's bytes and a 4-byte length (Parquet PLAIN)."""
    import pyarrow as pa
    import pyarrow.compute as pc

    n = 0
    for col in table.columns:
        if pa.types.is_dictionary(col.type):
            n += int(pc.sum(pc.binary_length(col.cast(col.type.value_type))).as_py() or 0) + 4 * len(col)
        else:
            n += col.nbytes
    return int(n)


def _finite(x):
    """Replace non-finite floats by None for strict JSON."""
    if isinstance(x, dict):
        return {k: _finite(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_finite(v) for v in x]
    if isinstance(x, (float, np.floating)) and not math.isfinite(float(x)):
        return None
    return x


def load_chain(store_path: str | Path) -> ProcessingChain:
    """The processing chain recorded in a store's manifest (for ``compare``)."""
    from rigpipe.store import Store

    m = Store.open(store_path).manifest
    if "processing_chain" not in m:
        raise InputError(f"{store_path}: no processing_chain in the manifest; run `rigpipe derive` first")
    return ProcessingChain.from_dict(m["processing_chain"])

