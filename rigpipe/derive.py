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
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable

import numpy as np

from rigpipe.errors import InputError
from rigpipe.signal import differentiate as dif
from rigpipe.signal import encoder as enc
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
    if not p_rpm > 0:
        raise InputError(f"pinion speed {p_rpm:.3g} rpm: the shafts do not turn; nothing to derive")
    mesh = met.mesh_frequency(p_rpm, zp)
    shaft_hz = {"pinion": p_rpm / 60.0, "gear": p_rpm / 60.0 * zp / zg}
    # speed range (20 chunks, none across a gap), for the grid rate of a run-up
    rng_rpm = None
    ref_shaft = "pinion" if "pinion" in angles else "gear" if "gear" in angles else None
    if ref_shaft is not None:
        a = angles[ref_shaft]
        idx = np.linspace(0, t.size - 1, 21).astype(np.int64)
        sid = np.searchsorted(np.array([sa for sa, _ in segs]), idx, side="right") - 1
        same = sid[1:] == sid[:-1]
        if same.any():
            w = (np.diff(a[idx]) / np.diff(t[idx]))[same]
        else:                          # every chunk spans a gap: the segments' mean speeds
            w = np.array([(a[sb - 1] - a[sa]) / (t[sb - 1] - t[sa]) for sa, sb in segs])
        w = w * 60 / (2 * np.pi) * (1.0 if ref_shaft == "pinion" else zg / zp)
        rng_rpm = (float(w.min()), float(w.max()))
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
                   f"{'record' if len(segs) == 1 else 'longest contiguous segment'} holds {usable:.3f} s after "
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

    # ---- each segment onto the uniform grid, filtered and differentiated on its own, trimmed
    n_trim = int(math.ceil(ch.trim_s * fs))
    kw = dict(cutoff_hz=ch.cutoff_hz, method=ch.method, transition_hz=ch.transition_hz, ripple_db=ch.ripple_db,
              butter_order=ch.butter_order, savgol_polyorder=ch.savgol_polyorder, end_taper=ch.end_taper)
    pieces: list[dict[str, np.ndarray]] = []
    skipped: list[float] = []
    # several segments: one TE reference (the first sample's angles; exact across gaps) for all
    te_ref = ((float(angles["pinion"][0]), float(angles["gear"][0]))
              if len(segs) > 1 and len(angles) == 2 else None)
    for a, b in segs:
        ts = t[a:b]
        d_s = float(ts[-1] - ts[0])
        if ts.size >= 2 and abs((ts.size - 1) / d_s - fs) <= 1e-6 * fs and np.allclose(np.diff(ts), 1.0 / fs,
                                                                                         rtol=1e-6, atol=1e-12):
            g = ts
            on = lambda x, m, a=a, b=b: np.asarray(x[a:b], dtype=np.float64)  # noqa: E731
        else:
            g = resample.uniform_grid(ts[0], ts[-1], fs)
            on = lambda x, m, a=a, b=b, ts=ts, g=g: resample.to_grid(ts, x[a:b], g, method=m)  # noqa: E731
        if g.size <= 2 * n_trim + 16:
            skipped.append(d_s)
            continue
        pieces.append(_derive_segment(g, on, n_trim, fs, kw, angles, acc, axial_displacement, base_radii, (zp, zg),
                                      ch.interpolation, te_ref))
    if not pieces:
        if len(segs) == 1:
            raise InputError(f"record of {dur:.4f} s is too short for the chain: {2 * ch.trim_s:.4f} s of filter "
                             f"start-up is trimmed at {fs:.0f} Hz")
        raise InputError(f"no contiguous segment is long enough for the chain: the longest of {len(segs)} holds "
                         f"{longest:.4f} s and {2 * ch.trim_s:.4f} s of filter start-up is trimmed from each "
                         f"at {fs:.0f} Hz ({dur:.4f} s between the gaps in all)")
    out = {k: np.concatenate([p[k] for p in pieces]) if len(pieces) > 1 else pieces[0][k] for k in pieces[0]}
    lens = np.array([p["time_s"].size for p in pieces], dtype=np.int64)
    ends = np.cumsum(lens)
    oseg = [(int(e - n), int(e)) for n, e in zip(lens, ends)]
    seg_info = {"count": len(segs), "analysed": len(pieces), "analysed_s": float(lens.sum() / fs),
                "lengths_s": [float(n / fs) for n in lens], "too_short": len(skipped),
                "too_short_s": float(sum(skipped)), "trim_s": float(ch.trim_s)}
    if skipped:
        nts.append(f"{len(skipped)} contiguous segment(s) between gaps ({sum(skipped):.4f} s in all) shorter than "
                   f"the chain's {2 * ch.trim_s:.4f} s of filter start-up: left out")
    if "te_m" in out:
        out["te_m"] -= out["te_m"].mean()
    if "pinion_angle_rad" in out:
        out["mesh_cycle"] = (out["pinion_angle_rad"] - out["pinion_angle_rad"][0]) * zp / (2 * np.pi)
    elif "gear_angle_rad" in out:
        out["mesh_cycle"] = (out["gear_angle_rad"] - out["gear_angle_rad"][0]) * zg / (2 * np.pi)
    if len(angles) == 2 and base_radii is None:
        nd["te_m"] = nd["loa_acceleration_m_s2"] = "no base radii given"
    elif len(angles) < 2:
        missing = [s for s in ("pinion", "gear") if s not in angles]
        why = (f"no {' and no '.join(missing)} encoder: TE = Rbp·φp − Rbg·φg and Δẍ = φ̈p·Rbp − φ̈g·Rbg "
               f"(seed 003) need both shaft angles")
        nd.setdefault("te_m", why)
        nd.setdefault("loa_acceleration_m_s2", why)
    axial_info = None
    if axial_displacement is not None:
        pa = (out["pinion_angle_rad"] if "pinion_angle_rad" in out else
              out["gear_angle_rad"] * zg / zp if "gear_angle_rad" in out else None)
        if pa is None:
            nd["axial_short_m"] = nd["axial_long_m"] = ("no shaft encoder: the short- and long-period parts "
                                                        "(seed 004 §2) are averages over the mesh phase")
        else:
            comp = loa.axial_components(out["axial_displacement_m"], pa, (zp, zg))
            out["axial_short_m"] = comp["short"]
            if comp["long"] is not None:
                out["axial_long_m"] = comp["long"]
            else:
                nd["axial_long_m"] = comp["why"]
            axial_info = {"static_m": comp["static"], "long_period_mesh_cycles": loa.hunting_mesh_cycles((zp, zg)),
                          "short_rms_m": met.rms(comp["short"]),
                          "long_rms_m": None if comp["long"] is None else met.rms(comp["long"]),
                          "residual_rms_m": met.rms(comp["residual"])}

    # ---- stationarity (the one-revolution moving average within each segment)
    ref = "pinion" if "pinion_speed_rpm" in out else "gear" if "gear_speed_rpm" in out else None
    stationary = True
    speed_info = {}
    if ref is not None:
        win = max(int(round(fs / ch.shaft_hz[ref])), 1)
        slows = []
        for a, b in oseg:
            sp = out[f"{ref}_speed_rpm"][a:b]
            if sp.size > win:
                c = np.concatenate(([0.0], np.cumsum(sp - sp[0])))
                slows.append((c[win:] - c[:-win]) / win + sp[0])
            else:
                slows.append(np.array([sp.mean()]))
        slow = np.concatenate(slows)
        var = met.speed_variation(slow)
        speed_info = {"reference": ref, "mean_rpm": float(out[f"{ref}_speed_rpm"].mean()), "min_rpm": float(slow.min()),
                      "max_rpm": float(slow.max()), "variation": var}
        stationary = var <= ch.max_speed_variation
        if not stationary and unsteady == "error":
            raise InputError(
                f"{ref} speed varies {slow.min():.1f}–{slow.max():.1f} rpm (±{100 * var:.1f} %), more than the "
                f"±{100 * ch.max_speed_variation:.1f} % a stationary spectrum allows; use speed-binned metrics "
                f"(rigpipe derive STORE --unsteady bin) or raise max_speed_variation")

    # ---- metrics and spectra (over all segments: RMS of the concatenation = length-weighted;
    # spectra per segment, combined by their number of Welch windows; TSA over all whole revolutions)
    import pandas as pd

    frames = []
    sig_metrics: dict[str, Any] = {}
    analysed = [k for k in out if k.endswith(("_m", "_m_s2")) and k != "time_s"]
    floors = _closed_form_floors(encoders, base_radii, speed_info, ch) if encoders and base_radii else {}
    sg = oseg if len(oseg) > 1 else None
    apos: dict[str, Any] = {}
    for name in analysed:
        x = out[name]
        m = met.summary(x, name=name)
        m["unit"] = "m" if name.endswith("_m") else "m/s^2"
        if stationary and "amplitude" in want:
            f, amp = spectra.amplitude_spectrum(x, fs, ch.resolution_hz, window=ch.spectrum_window,
                                                overlap=ch.overlap, average=ch.averaging, name=name, segments=sg)
            m["harmonics"] = spectra.mesh_harmonics(f, amp, ch.mesh_hz, ch.harmonics, shaft_hz=ch.shaft_hz,
                                                    n_sidebands=ch.n_sidebands, max_hz=ch.cutoff_hz)
            frames.append(_rows(name, "amplitude", f, amp, "Hz", m["unit"]))
        if stationary and "psd" in want:
            fp, P = spectra.psd(x, fs, ch.resolution_hz, window=ch.psd_window, overlap=ch.overlap,
                                average=ch.averaging, name=name, segments=sg)
            emp = noise.empirical_floor(fp, P, ch.mesh_hz, ch.cutoff_hz, shaft_hz=ch.shaft_hz,
                                        n_sidebands=ch.n_sidebands)
            nf = {"empirical": emp}
            if name in floors:
                nf["closed_form"] = floors[name]
            m["noise_floor"] = nf
            m["snr_db"] = noise.snr_db(m["rms"], max(nf.values()))
            frames.append(_rows(name, "psd", fp, P, "Hz", f"({m['unit']})^2/Hz"))
        for shaft in ([s for s in ("pinion", "gear") if f"{s}_angle_rad" in out] if want & {"tsa", "order"} else ()):
            spr = int(2 * round(fs / ch.shaft_hz[shaft] / 2))
            try:
                if shaft not in apos:
                    apos[shaft] = _angle_positions(out[f"{shaft}_angle_rad"], oseg, spr, shaft)
                th, parts = apos[shaft]
                xt = np.concatenate([resample.sample_at(x[a:b], pos) for (a, b), pos in parts])
                if "tsa" in want:
                    av, R = spectra.tsa(xt, spr, name=name)
                    frames.append(_rows(name, f"tsa_{shaft}", th[:spr], av, "rad", m["unit"]))
                    m[f"tsa_{shaft}_revolutions"] = R
                if "order" in want:
                    bounds = np.cumsum([0] + [p.size for _, p in parts])
                    o, oa = spectra.order_spectrum(xt, spr, ch.order_resolution, name=name,
                                                   segments=list(zip(bounds[:-1], bounds[1:])) if len(parts) > 1 else None)
                    frames.append(_rows(name, f"order_{shaft}", o, oa, "order", m["unit"]))
            except InputError as exc:
                nd[f"{name} order/TSA ({shaft})"] = str(exc)
        if not stationary and ref is not None:
            b = met.speed_binned_rms(x, out[f"{ref}_speed_rpm"], ch.speed_bins)
            m["speed_binned_rms"] = {k: v.tolist() for k, v in b.items()}
        sig_metrics[name] = m
    if not stationary:
        nd["amplitude spectrum, PSD, mesh harmonics"] = (
            f"speed varies ±{100 * speed_info['variation']:.1f} % (> ±{100 * ch.max_speed_variation:.1f} %); "
            f"stationary spectra would smear; speed-binned RMS and order spectra given instead")
    spec_df = _spectra_frame(frames)
    metrics = {
        "mesh_frequency_hz": ch.mesh_hz, "shaft_frequency_hz": ch.shaft_hz, "pinion_speed_rpm": p_rpm,
        "speed": speed_info, "stationary": stationary,
        "duration_s": float(sum(out["time_s"][b - 1] - out["time_s"][a] for a, b in oseg)), "segments": seg_info,
        "grid_rate_hz": fs, "cutoff_hz": ch.cutoff_hz, "signals": sig_metrics,
        "axial": axial_info, "not_derived": nd, "notes": nts, "processing_chain": ch.to_dict(),
        "time_origin_ns": int(time_origin_ns),
        "reduced": None if not ch.reduced else {
            "cutoff_hz": ch.cutoff_hz, "mesh_frequency_hz": ch.mesh_hz,
            "derived": "shaft speeds, TE and LOA acceleration band-limited to the cut-off; order spectra and TSA",
            "not_derived": "mesh harmonics and their sidebands (above the cut-off)",
            "shaft_orders_below_cutoff": {k: int(ch.cutoff_hz // v) for k, v in ch.shaft_hz.items() if v > 0}},
        **(extra_metrics or {}),
    }
    return DeriveResult(signals=out, metrics=metrics, spectra=spec_df, chain=ch, not_derived=nd, notes=nts,
                        time_origin_ns=int(time_origin_ns))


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


def _derive_segment(g, on, n_trim, fs, kw, angles, acc, axial, base_radii, teeth,
                    interpolation: str = "pchip", te_ref: tuple[float, float] | None = None) -> dict[str, np.ndarray]:
    """The time-domain chain on one contiguous segment (grid ``g``; ``on(x, method)`` puts an input
    on it): speeds, angular accelerations, TE, Δẍ (seed 003), accelerometers, axial displacement
    and acceleration, each trimmed by ``n_trim`` samples at both ends."""
    zp, zg = teeth
    sl = slice(n_trim, g.size - n_trim)
    out: dict[str, np.ndarray] = {"time_s": g[sl]}
    grid_angle, alpha = {}, {}
    for shaft, a in angles.items():
        ag = on(a, interpolation)
        w0 = (ag[-1] - ag[0]) / (g[-1] - g[0])
        dev = ag - ag[0] - w0 * (g - g[0])
        grid_angle[shaft] = ag
        speed = dif.derivative(dev, fs, 1, **kw) + w0
        alpha[shaft] = dif.derivative(dev, fs, 2, **kw)
        out[f"{shaft}_angle_rad"] = ag[sl]
        out[f"{shaft}_speed_rpm"] = speed[sl] * 60 / (2 * np.pi)
        out[f"{shaft}_angular_acceleration_rad_s2"] = alpha[shaft][sl]
    if len(grid_angle) == 2 and base_radii is not None:
        rbp, rbg = base_radii
        te = loa.transmission_error(grid_angle["pinion"], grid_angle["gear"], rbp, rbg, (zp, zg), ref=te_ref,
                                    remove_mean=te_ref is None)
        out["te_m"] = dif.derivative(te, fs, 0, **kw)[sl]
        out["loa_acceleration_m_s2"] = loa.loa_acceleration(alpha["pinion"], alpha["gear"], rbp, rbg)[sl]
    for name, x in acc.items():
        out[f"{name}_m_s2"] = dif.derivative(on(x, "cubic"), fs, 0, **kw)[sl]
    if axial is not None:
        z = dif.derivative(on(axial, "cubic"), fs, 0, **kw)
        out["axial_displacement_m"] = z[sl]
        out["axial_acceleration_m_s2"] = dif.derivative(z, fs, 2, **kw)[sl]
    return out


def _angle_positions(angle, oseg, spr: int, shaft: str):
    """Uniform-angle positions over the whole revolutions of each segment (none across a gap):
    (theta of one segment, [(segment, positions within it), ...]); segments with less than one
    whole revolution are left out, none with one is an InputError."""
    parts, th, why = [], None, ""
    for a, b in oseg:
        try:
            t_, pos = resample.angle_positions(angle[a:b], spr, name=f"{shaft} angle")
        except InputError as exc:
            why = str(exc)
            continue
        th = t_ if th is None else th
        parts.append(((a, b), pos))
    if not parts:
        raise InputError(why)
    return th, parts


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


def _encoder_angle(store, sensor, chain: ProcessingChain, teeth: int, notes: list, grad: dict, origin_ns: int = 0):
    """(times s since ``origin_ns``, angle rad, encoder description, source Nyquist or None) of one
    encoder channel."""
    name = sensor.name
    arr = _arrays_enough(store, sensor)
    e = store.meta(name)
    meta = dict(e.get("meta") or {})
    cal = sensor.calibration
    kind = e.get("kind", "")
    if "tick" in arr:
        lines = int(meta.get("lines_per_rev") or cal.lines_per_rev or 0)
        fc = float(meta.get("counter_clock_hz") or cal.counter_clock_hz or 0)
        t = enc.edge_times(arr["tick"], fc, time_ns=arr.get("time_ns"), origin_ns=origin_ns, name=name)
        if "edge_index" in arr:
            j = np.asarray(arr["edge_index"], dtype=np.int64)
        else:                 # no index: the lines missing in a gap estimated from the edge spacing
            d = np.diff(t)
            typ = resample.typical_step(t)
            miss = np.where(d > resample.GAP_FACTOR * typ, np.rint(d / typ) - 1, 0).astype(np.int64)
            j = np.concatenate(([0], np.cumsum(1 + miss)))
            if miss.any():
                notes.append(f"{name}: no edge_index; {int(miss.sum())} edge(s) missing in "
                             f"{int(np.count_nonzero(miss))} gap(s) estimated from the edge spacing "
                             f"(the angle after a gap is exact only with the edge index)")
        ang = enc.edge_angles(j, lines, name=name)
        revs = j.size / max(lines, 1)
        if chain.graduation_correction and revs < chain.graduation_min_revolutions:
            notes.append(f"{name}: graduation correction not applied: {revs:.1f} revolutions recorded, "
                         f"{chain.graduation_min_revolutions} needed for the synchronous average")
        elif chain.graduation_correction:
            try:
                ex = enc.mesh_exclusion_orders(teeth, lines, width=chain.graduation_exclude_width)
                est = enc.estimate_graduation_error(t, j, lines, exclude_orders=ex, name=name)
                ang = enc.corrected_angles(j, lines, est.error_rad)
                grad[sensor.shaft] = {**est.summary(), "method": "synchronous average of edge intervals "
                                      "(Resor, Trethewey & Maynard 2005), mesh orders k·z and order 1 excluded"}
            except InputError as exc:
                notes.append(f"{name}: graduation correction not applied: {exc}")
        return t, ang, {"type": "edges", "lines": lines, "counter_clock_hz": fc}, None
    t = resample.seconds_since(arr["time_ns"], origin_ns)
    if "angle_rad" in arr:
        ang = np.asarray(arr["angle_rad"], dtype=np.float64)
        cpr = None
    elif "count" in arr:
        cpr = int(meta.get("lines_per_rev") or cal.lines_per_rev or meta.get("counter_range") or cal.counter_range or 0)
        if cpr <= 0:
            raise InputError(f"{name}: position counts need lines_per_rev (counts per revolution)")
        ang = enc.position_angle(arr["count"], cpr, meta.get("counter_range") or cal.counter_range or cpr)
    else:
        raise InputError(f"{name}: encoder channel of kind {kind!r} has neither tick, count nor angle_rad")
    rate = 1.0 / resample.typical_step(t, meta.get("nominal_rate_hz"))
    desc = {"type": "position", "counts_per_rev": cpr, "rate_hz": rate} if cpr else None
    return t, ang, desc, rate / 2.0


#: fewest samples of a channel derive can use (a cubic through 4 points; 2 edges for a speed)
MIN_SAMPLES = 4


def _arrays_enough(store, sensor) -> dict[str, np.ndarray]:
    """The channel's arrays, or an InputError naming the rig sensor and its sample count when it
    has too few (e.g. a CAN sensor whose frames are on another bus: none decoded)."""
    arr = store.arrays(sensor.name)
    n = int(np.asarray(arr.get("time_ns", ())).size)
    if n < MIN_SAMPLES:
        src = sensor.source
        where = (f" (CAN {src.can_signal}{f' on bus {src.bus}' if src.bus is not None else ''})" if src.is_can
                 else f" (topic {src.topic})" if src.topic else "")
        raise InputError(f"{store.path}: rig sensor {sensor.name}{where}: {n} sample(s) in the recording; derive "
                         f"needs at least {MIN_SAMPLES} (check the sensor's topic / CAN id and bus in the rig "
                         f"description)")
    return arr


def _sampled(store, sensor, origin_ns: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """(times s since ``origin_ns``, calibrated SI values) of a sampled channel."""
    arr = _arrays_enough(store, sensor)
    cal = sensor.calibration
    gain, bias, _ = cal.to_si(sensor.kind)
    t = resample.seconds_since(arr["time_ns"], origin_ns)
    if "value" in arr:
        x = loa.calibrate(arr["value"], gain, bias)
    elif all(k in arr for k in ("x", "y", "z")):
        xyz = np.stack([arr["x"], arr["y"], arr["z"]], axis=1).astype(np.float64)
        x = loa.calibrate(xyz, gain, bias)
        if cal.axis in ("x", "y", "z"):
            x = x[:, "xyz".index(cal.axis)]
    else:
        raise InputError(f"{sensor.name}: no value column (value or x, y, z)")
    return t, x


def derive_store(store_path: str | Path, *, unsteady: str = "error", progress: Callable[[str], None] | None = None,
                 write: bool = True, fit_to_sources: bool = False, **settings) -> DeriveResult:
    """Derive TE, LOA acceleration, axial displacement, metrics and spectra of a store.

    Parameters
    ----------
    store_path : path of a ``<stem>.rigpipe`` store
    unsteady : ``"error"`` or ``"bin"`` (see :func:`apply_chain`)
    progress : callable(stage), optional
    write : write ``derived.parquet``, ``metrics.json``, ``spectra.parquet`` and the
        manifest's ``processing_chain`` (atomically: temporary file, then rename)
    **settings : :class:`ProcessingChain` fields (``harmonics``, ``cutoff_hz``,
        ``rate_hz``, ``method``, ``graduation_correction``, ``resolution_hz``, ...)

    Returns
    -------
    DeriveResult
    """
    from rigpipe.store import Store

    chain = ProcessingChain.from_settings(**settings)
    st = Store.open(store_path)
    rig = st.rig
    zp, zg = (int(v) for v in rig.gear_pair.teeth)
    say = progress or (lambda s: None)
    notes: list[str] = []
    nd: dict[str, str] = {}
    grad: dict[str, Any] = {}
    spans: dict[str, tuple[float, float]] = {}
    src: dict[str, tuple[np.ndarray, np.ndarray, str]] = {}
    nyq: dict[str, float] = {}
    encs: dict[str, dict] = {}
    present = set(st.channel_names)
    origin = st.time_origin_ns            # int64 ns; every float time below is relative to it
    chan_of: dict[str, str] = {}          # source key -> channel
    step: dict[str, float] = {}           # channel -> typical sample / edge step, s
    say("encoders")
    for shaft, z in (("pinion", zp), ("gear", zg)):
        s = rig.encoder(shaft)
        if s is None or s.name not in present:
            nd[f"{shaft}_speed_rpm"] = (f"no {shaft} encoder in the "
                                        f"{'rig description' if s is None else 'recording'}")
            continue
        t, a, desc, ny = _encoder_angle(st, s, chain, z, notes, grad, origin)
        met.check_finite(a, s.name, t)
        src[f"{shaft}_angle"] = (t, a)
        chan_of[f"{shaft}_angle"] = s.name
        step[s.name] = resample.typical_step(t)
        spans[s.name] = (float(t[0]), float(t[-1]))
        if ny:
            nyq[s.name] = ny
        if desc:
            encs[shaft] = desc
    say("sampled channels")
    accs: dict[str, tuple] = {}
    axial = None
    unknown_dirs = []
    for s in rig.sensors:
        if s.name not in present or s.kind not in ("accelerometer", "displacement"):
            continue
        t, x = _sampled(st, s, origin)
        met.check_finite(x, s.name, t)
        spans[s.name] = (float(t[0]), float(t[-1]))
        step[s.name] = resample.typical_step(t, (st.meta(s.name).get("meta") or {}).get("nominal_rate_hz"))
        nyq[s.name] = 0.5 / step[s.name]
        if s.kind == "accelerometer":
            if x.ndim == 2:
                accs[f"{s.name}_loa"] = (t, x @ loa.LOA_UNIT)
                chan_of[f"{s.name}_loa"] = s.name
                continue
            accs[s.name] = (t, x)
            chan_of[s.name] = s.name
            p = loa.project_onto_loa(x, s.direction)
            if p is not None and not (isinstance(s.direction, str) and s.direction.lower() == "loa"):
                accs[f"{s.name}_loa"] = (t, p)
                chan_of[f"{s.name}_loa"] = s.name
            elif p is None:
                unknown_dirs.append(s.name)
        elif axial is None and (s.direction in (None, "axial", "z") or s.kind == "displacement"):
            axial = (t, x, s.name)
            chan_of["axial"] = s.name
    if unknown_dirs:
        nd["accelerometer projection onto the line of action"] = (
            f"{', '.join(unknown_dirs)}: direction not given, named without a fixed vector (radial, tangential), or perpendicular to the line of action")
    if not spans:
        raise InputError(f"{store_path}: no encoder, accelerometer or displacement channel to derive from")
    t0, t1 = resample.common_span(spans)
    say("grid")
    # mesh from the encoders' mean speed, to pick the grid rate (edge angles are exact across gaps)
    prpm = None
    if "pinion_angle" in src:
        tt, aa = src["pinion_angle"]
        prpm = abs(aa[-1] - aa[0]) / (tt[-1] - tt[0]) * 60 / (2 * np.pi)
    elif "gear_angle" in src:
        tt, aa = src["gear_angle"]
        prpm = abs(aa[-1] - aa[0]) / (tt[-1] - tt[0]) * 60 / (2 * np.pi) * zg / zp
    else:
        prpm = rig.operating_point.pinion_speed_rpm
    chain, note = fit_chain(chain, met.mesh_frequency(prpm, zp), nyq, fit_to_sources)
    if note:
        notes.append(note)
    pre = chain.resolved(met.mesh_frequency(prpm, zp), {"pinion": prpm / 60, "gear": prpm / 60 * zp / zg})
    fs = float(pre.rate_hz)
    # ---- gaps: the runs of each source between steps longer than GAP_FACTOR typical steps and one
    # grid period (a shorter hole, e.g. a few missing edges, lies within one grid cell and is bridged)
    every = {"pinion_angle": src.get("pinion_angle"), "gear_angle": src.get("gear_angle"), **accs,
             "axial": axial[:2] if axial else None}
    runs: dict[str, np.ndarray] = {}
    chan_spans: dict[str, list[tuple[float, float]]] = {}
    per_channel: dict[str, dict] = {}
    for k, v in every.items():
        if v is None:
            continue
        c = chan_of[k]
        r = resample.contiguous_runs(v[0], max(resample.GAP_FACTOR * step[c], 1.0 / fs))
        runs[k] = r
        if c not in chan_spans:
            tt = v[0]
            chan_spans[c] = [(float(tt[a]), float(tt[b - 1])) for a, b in r]
            holes = [(float(tt[b - 1]), float(tt[b])) for _, b in r[:-1]]
            per_channel[c] = {"gaps": len(holes), "total_s": float(sum(h1 - h0 for h0, h1 in holes))}
    seg_t = resample.intersect_spans([chan_spans[c] for c in sorted(chan_spans)])
    if not seg_t:
        desc = ", ".join(f"{c} {v['gaps']} gap(s)" for c, v in per_channel.items())
        raise InputError(f"{store_path}: the channels' contiguous runs between gaps never overlap in time ({desc})")
    # one grid lattice t0 + k/fs; each segment takes the grid points inside it
    g0 = seg_t[0][0]
    ks = [(int(math.ceil((a - g0) * fs - 1e-9)), int(math.floor((b - g0) * fs + 1e-9))) for a, b in seg_t]
    grid_parts = [g0 + np.arange(k0, k1 + 1, dtype=np.float64) / fs for k0, k1 in ks if k1 > k0]
    grid = np.concatenate(grid_parts)
    bounds = np.cumsum([0] + [g.size for g in grid_parts])
    segments = list(zip(bounds[:-1].tolist(), bounds[1:].tolist()))

    def on_grid(k, t, x, method):
        r = runs[k]
        first = t[r[:, 0]]
        parts = []
        for g in grid_parts:
            i = int(np.searchsorted(first, g[0] + 1e-12, side="right")) - 1
            a, b = r[i]
            parts.append(resample.to_grid(t[a:b], x[a:b], g, method=method, name=chan_of[k]))
        return np.concatenate(parts)

    ongrid = {k: on_grid(k, t, x, "pchip") for k, (t, x) in src.items()}
    acc_g = {k: on_grid(k, t, x, "cubic") for k, (t, x) in accs.items()}
    ax_g = on_grid("axial", axial[0], axial[1], "cubic") if axial else None
    try:
        rb = base_radii(rig.gear_pair)
    except InputError as exc:
        rb = None
        notes.append(f"base radii unavailable: {exc}")
    say("derive")
    res = apply_chain(chain if chain.rate_hz else dataclasses.replace(chain, rate_hz=pre.rate_hz), grid,
                      pinion_angle=ongrid.get("pinion_angle"), gear_angle=ongrid.get("gear_angle"),
                      accelerations=acc_g, axial_displacement=ax_g, base_radii=rb, teeth=(zp, zg),
                      nominal_pinion_rpm=rig.operating_point.pinion_speed_rpm, source_nyquist_hz=nyq,
                      encoders=encs, unsteady=unsteady, fit_to_sources=fit_to_sources, not_derived=nd, notes=notes,
                      extra_metrics={"graduation_correction": grad, "base_radii_m": list(rb) if rb else None,
                                     "scalars": _scalars.summarise(st),   # temperatures etc.: mean/min/max
                                     "store": str(Path(store_path))}, time_origin_ns=origin,
                      segments=segments if len(segments) > 1 else None)
    if not res.metrics.get("stationary", True):         # run-up / run-down: order cuts, resonances
        from rigpipe.runup import attach

        attach(res, teeth=(zp, zg))
    gaps = _gap_summary(seg_t, (t0, t1), per_channel, res.metrics["segments"])
    res.metrics["gaps"] = gaps
    if gaps["count"]:
        res.notes.append(gap_line(gaps))
    if write:
        say("write")
        write_outputs(st, res)
    return res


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


def write_outputs(st, res: DeriveResult) -> None:
    """Write derived.parquet, metrics.json, spectra.parquet atomically and record the chain.

    One store stage (``derive``, :meth:`rigpipe.store.Store.writing_stage`): under the store's
    lock, the manifest's ``stages.derive`` is recorded last; a failure removes the three files
    and records why (a full disk is an InputError naming the space needed)."""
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
    tab = pa.table({k: np.asarray(v) for k, v in res.signals.items()}).replace_schema_metadata(md)
    spec = pa.Table.from_pandas(res.spectra, preserve_index=False)
    metrics = _dumps(_finite(res.metrics))
    needed = _plain_bytes(tab) + _plain_bytes(spec) + len(metrics)   # for the message of a full disk
    with st.writing_stage("derive", chain, needed_bytes=needed, drop=("processing_chain", "derived")) as entries:
        _atomic_parquet(tab, st.file("derived.parquet"))
        _atomic_parquet(spec, st.file("spectra.parquet"))
        atomic_write_text(st.file("metrics.json"), metrics)
        from rigpipe.runup import write_tables

        extra = write_tables(st, res, _atomic_parquet)     # runup.parquet, waterfall.parquet (or stale ones removed)
        entries.update(processing_chain=chain,
                       derived={"files": ["derived.parquet", "metrics.json", "spectra.parquet", *extra],
                                "time_origin_ns": int(res.time_origin_ns), "gaps": res.metrics.get("gaps"),
                                "signals": [k for k in res.signals if k != "time_s"],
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

