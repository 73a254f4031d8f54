"""Spectra: amplitude spectrum, Welch PSD, mesh harmonics and shaft-order
sidebands, order spectrum, time-synchronous average.

Conventions
-----------
- The **amplitude spectrum** is Welch-averaged (``scipy.signal.welch``,
  ``scaling="spectrum"``; P. D. Welch, IEEE Trans. Audio Electroacoust. 15, 1967)
  with a flat-top window by default, and gives the *peak amplitude* of a sinusoid,
  ``A = sqrt(2·P)``. The flat-top window keeps the scalloping loss below 0.1 %
  wherever the tone falls between bins (Heinzel, Rüdiger & Schilling, "Spectrum and
  spectral density estimation by the DFT", MPI Hannover 2002, §D.1.4), which is
  what a harmonic amplitude read from one bin needs.
- The **PSD** is Welch's density (Hann window, 50 % overlap by default), one-sided,
  in unit²/Hz.
- ``resolution_hz`` is the bin spacing f_s/n_perseg, n_perseg rounded up to an
  FFT-friendly length; the record must hold at least one segment.
"""
from __future__ import annotations

import numpy as np
from scipy import signal

from rigpipe.errors import InputError


def segment_length(fs: float, resolution_hz: float, n: int, *, name: str = "signal") -> int:
    """Welch segment length for a bin spacing, checking that the record (or its longest
    contiguous segment, ``n`` samples) is long enough."""
    if not resolution_hz > 0:
        raise InputError(f"{name}: frequency resolution {resolution_hz} Hz must be > 0")
    nper = _fast_len(fs, resolution_hz)
    if nper > n:
        raise InputError(f"{name}: record of {n / fs:.3f} s is too short for a {resolution_hz:.3g} Hz "
                         f"resolution (needs at least {nper / fs:.3f} s)")
    return max(nper, 8)


def amplitude_spectrum(x: np.ndarray, fs: float, resolution_hz: float, *, window: str = "flattop",
                       overlap: float = 0.5, average: str = "mean", name: str = "signal",
                       segments: list[tuple[int, int]] | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Welch-averaged peak-amplitude spectrum (unit of x). See module conventions and
    :func:`welch_segments` for ``segments``."""
    f, p = welch_segments(x, fs, resolution_hz, window=window, overlap=overlap, average=average,
                          scaling="spectrum", name=name, segments=segments)
    return f, np.sqrt(2.0 * p)


def psd(x: np.ndarray, fs: float, resolution_hz: float, *, window: str = "hann", overlap: float = 0.5,
        average: str = "mean", name: str = "signal",
        segments: list[tuple[int, int]] | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Welch power spectral density, one-sided (unit²/Hz); ``segments`` as in :func:`welch_segments`."""
    return welch_segments(x, fs, resolution_hz, window=window, overlap=overlap, average=average,
                          scaling="density", name=name, segments=segments)


def welch_segments(x: np.ndarray, fs: float, resolution_hz: float, *, window: str, overlap: float,
                   average: str, scaling: str, name: str = "signal",
                   segments: list[tuple[int, int]] | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Welch's estimate over the contiguous ``segments`` (index ranges [start, stop) of ``x``)
    of a record with gaps: no window spans a gap. Each segment holding at least one window
    gives its Welch average; they are combined weighted by their number of windows, which is
    Welch's average over all the windows of all segments (P. D. Welch, IEEE Trans. Audio
    Electroacoust. 15, 1967, eq. (3)). Segments shorter than one window are left out; when
    none holds a window it is an InputError naming the longest segment."""
    x = np.asarray(x, dtype=np.float64)
    segs = [(0, x.size)] if not segments else [(int(a), int(b)) for a, b in segments]
    longest = max(b - a for a, b in segs)
    nper = segment_length(fs, resolution_hz, longest, name=name)
    _, nover, step = welch_lattice(fs, resolution_hz, overlap)
    parts = []
    for a, b in segs:
        n = b - a
        if n < nper:
            continue
        f, p = signal.welch(x[a:b], fs=fs, window=window, nperseg=nper, noverlap=nover, detrend="constant",
                            scaling=scaling, average=average)
        parts.append((p, 1 + (n - nper) // step))
    if len(parts) == 1:
        return f, parts[0][0]
    return f, sum(p * k for p, k in parts) / sum(k for _, k in parts)


def welch_lattice(fs: float, resolution_hz: float, overlap: float) -> tuple[int, int, int]:
    """(n_perseg, n_overlap, step) of the Welch windows for a bin spacing: window k of a contiguous
    segment starting at sample a covers [a + k·step, a + k·step + n_perseg) (as
    :func:`scipy.signal.welch` places them; shared with :mod:`rigpipe.signal.accumulate`)."""
    nper = max(_fast_len(fs, resolution_hz), 8)
    nover = int(overlap * nper)
    return nper, nover, max(nper - nover, 1)


def peak_near(f: np.ndarray, amp: np.ndarray, f0: float, search_bins: int = 2) -> tuple[float, float]:
    """(frequency, amplitude) of the spectral line near f0: the largest bin within
    ±search_bins of f0 gives the amplitude, the power centroid of ±2 bins around it
    the frequency (NaN beyond the spectrum)."""
    df = f[1] - f[0]
    i0 = int(round((f0 - f[0]) / df))
    lo, hi = max(i0 - search_bins, 0), min(i0 + search_bins + 1, f.size)
    if lo >= hi or f0 > f[-1]:
        return float("nan"), float("nan")
    i = lo + int(np.argmax(amp[lo:hi]))
    # frequency: power centroid over ±2 bins of the peak (the flat-top main lobe is
    # symmetric about the tone), which resolves the tone to a fraction of a bin
    a, b = max(i - 2, 0), min(i + 3, f.size)
    p = amp[a:b] ** 2
    fc = float(np.sum(f[a:b] * p) / np.sum(p)) if np.sum(p) > 0 else float(f[i])
    return fc, float(amp[i])


def mesh_harmonics(f: np.ndarray, amp: np.ndarray, mesh_hz: float, n_harmonics: int, *,
                   shaft_hz: dict[str, float] | None = None, n_sidebands: int = 2,
                   search_bins: int = 2, max_hz: float | None = None) -> list[dict]:
    """Amplitudes at mesh harmonics 1..N and their shaft-order sidebands.

    Sidebands of harmonic k are read at ``k·f_m ± s·f_shaft`` for s = 1..n_sidebands
    and each shaft in ``shaft_hz`` (modulation by once-per-revolution errors of
    either wheel). Rows: ``harmonic``, ``shaft`` ("" for the harmonic itself),
    ``order`` (sideband index s, signed), ``f_expected``, ``f_found``, ``amplitude``.
    Lines above ``max_hz`` (e.g. the low-pass cut-off) are not reported.
    """
    rows = []
    top = max_hz if max_hz is not None else f[-1]
    for k in range(1, n_harmonics + 1):
        fk = k * mesh_hz
        if fk > top:
            break
        ff, a = peak_near(f, amp, fk, search_bins)
        rows.append({"harmonic": k, "shaft": "", "order": 0, "f_expected": fk, "f_found": ff, "amplitude": a})
        for shaft, fs_ in (shaft_hz or {}).items():
            for s in range(-n_sidebands, n_sidebands + 1):
                if s == 0:
                    continue
                fe = fk + s * fs_
                if 0 < fe <= top:
                    ff, a = peak_near(f, amp, fe, search_bins)
                    rows.append({"harmonic": k, "shaft": shaft, "order": s, "f_expected": fe,
                                 "f_found": ff, "amplitude": a})
    return rows


def order_spectrum(x_theta: np.ndarray, samples_per_rev: int, resolution_orders: float = 0.25, *,
                   window: str = "flattop", name: str = "signal",
                   segments: list[tuple[int, int]] | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Peak-amplitude spectrum over shaft orders of an angle-domain signal.

    The angle-domain samples (``samples_per_rev`` per revolution, from
    :func:`rigpipe.signal.resample.angle_domain`) play the role of time samples, so
    the "frequency" axis is in orders (cycles per revolution).
    """
    return amplitude_spectrum(x_theta, float(samples_per_rev), resolution_orders, window=window, name=name,
                              segments=segments)


def tsa(x_theta: np.ndarray, samples_per_rev: int, *, name: str = "signal") -> tuple[np.ndarray, int]:
    """Time-synchronous average over whole revolutions of an angle-domain signal.

    TSA(θ_k) = (1/R) Σ_r x(θ_k + 2π r) (McFadden, "A revised model for the
    extraction of periodic waveforms by time domain averaging", Mech. Syst. Signal
    Process. 1, 1987). Non-synchronous content falls as 1/√R.

    Returns (average over one revolution, R).
    """
    x = np.asarray(x_theta, dtype=np.float64)
    R = x.size // samples_per_rev
    if R < 2:
        raise InputError(f"{name}: {R} whole revolution(s); a synchronous average needs at least 2")
    return x[: R * samples_per_rev].reshape(R, samples_per_rev).mean(axis=0), R


def default_resolution(shaft_hz: dict[str, float]) -> float:
    """A tenth of the slowest shaft frequency, so that sidebands one shaft order off a
    mesh harmonic are well clear of its flat-top main lobe (±5 bins)."""
    return min(shaft_hz.values()) / 10.0 if shaft_hz else 1.0


def _fast_len(fs: float, resolution_hz: float) -> int:
    """Segment length: the FFT-friendly length (``scipy.fft.next_fast_len``) at or just
    above fs/resolution, so the bin spacing is at most the requested one."""
    from scipy.fft import next_fast_len

    return int(next_fast_len(max(int(round(fs / resolution_hz)), 8), real=True))


def round_resolution(fs: float, resolution_hz: float) -> float:
    """The bin spacing actually used: fs / n_perseg (see :func:`segment_length`)."""
    return fs / _fast_len(fs, resolution_hz)


def bins_per_window_mainlobe(window: str) -> int:
    """Half-width in bins of the window's main lobe (for guard bands)."""
    return {"flattop": 5, "hann": 2, "hamming": 2, "blackmanharris": 4, "boxcar": 1}.get(window, 4)
