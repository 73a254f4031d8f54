"""Accumulating metrics and spectra: the summary metrics, Welch spectra, TSA, order spectra and
speed-binned RMS of a long record, taken block by block, in memory that does not grow with the
record (issue 13). Each accumulator is a small class with explicit parameters (scipy.signal
style) and

- ``add(block, ...)``: take one block of derived signal,
- ``merge(other)``: combine with an accumulator that took other blocks (on another worker),
- ``result()``: the same value as the whole-array function of :mod:`rigpipe.signal` applied to
  the whole record (exact up to float64 summation order, ~1e-15 relative; docs/accumulating-metrics.md).

Sample indices
--------------
Blocks are placed by ``start``, the index of their first sample in the record (the index space
of ``segments`` in :func:`rigpipe.derive.derive`: the derived samples of all contiguous segments
one after the other). ``segments`` (sorted, disjoint ``[start, stop)`` ranges; ``stop`` None for
a last segment of unknown length) says where the gaps are: nothing is computed across a
segment boundary, as in :func:`rigpipe.signal.spectra.welch_segments`. Blocks may overlap (they
must, by ``needs_overlap_samples``, for a Welch window or a revolution to lie whole in one block);
each window or revolution is counted once:

- ``own=None``: every window (revolution) lying whole in the block that this accumulator has not
  counted yet (blocks added in any order to ONE accumulator);
- ``own=(a, b)``: only those whose first sample lies in ``[a, b)`` — for blocks spread over
  workers, whose owned ranges partition the record; :meth:`merge` refuses two accumulators that
  counted the same window.

``result(check=True)`` checks that every window (revolution) of the record was counted once and
raises ValueError naming the first one missing (a block plan without enough overlap is a
programming error, not bad input).
"""
from __future__ import annotations

import math

import numpy as np
from scipy import signal

from rigpipe.errors import InputError
from rigpipe.signal import metrics as met
from rigpipe.signal import noise, resample, spectra

_TWO_PI = 2 * np.pi


# --------------------------------------------------------------------------- moments
class Moments:
    """Mean, RMS of the fluctuation, std, peak-to-peak, kurtosis, crest factor and n of a signal
    taken block by block: :func:`rigpipe.signal.metrics.summary` of the concatenation.

    State: n, mean x̄ and the central sums M_p = Σ (x − x̄)^p (p = 2, 3, 4), min, max. A block's
    own state is computed in two passes over it; two states combine exactly (Pébay, "Formulas
    for robust, one-pass parallel computation of covariances and arbitrary-order statistical
    moments", Sandia report SAND2008-6212, 2008, eqs. (2.1)–(2.3), with Chan, Golub & LeVeque,
    "Updating formulae and a pairwise algorithm for computing sample variances", 1979, for M_2):
    with δ = x̄_b − x̄_a, n = n_a + n_b,

        x̄   = x̄_a + δ·n_b/n
        M_2 = M_2a + M_2b + δ²·n_a·n_b/n
        M_3 = M_3a + M_3b + δ³·n_a·n_b·(n_a − n_b)/n² + 3δ·(n_a·M_2b − n_b·M_2a)/n
        M_4 = M_4a + M_4b + δ⁴·n_a·n_b·(n_a² − n_a·n_b + n_b²)/n³
              + 6δ²·(n_a²·M_2b + n_b²·M_2a)/n² + 4δ·(n_a·M_3b − n_b·M_3a)/n

    Then RMS = std = √(M_2/n), kurtosis X_kv = n·M_4/M_2² (seed 001 §4), crest factor
    max(max − x̄, x̄ − min)/RMS.
    """

    def __init__(self, *, name: str = "signal"):
        self.name = name
        self.n = 0
        self.mean = 0.0
        self.m2 = self.m3 = self.m4 = 0.0
        self.min = math.inf
        self.max = -math.inf

    def add(self, x: np.ndarray, start: int | None = None) -> "Moments":
        """Take one block (every sample counts: blocks must not overlap; ``start`` only names the
        block in an error). Non-finite values are an InputError, as in ``metrics.summary``."""
        x = np.asarray(x, dtype=np.float64).ravel()
        if x.size == 0:
            return self
        bad = ~np.isfinite(x)
        if bad.any():
            where = "" if start is None else f" in the block at sample {start}"
            raise InputError(f"{self.name}: {int(bad.sum())} non-finite value(s){where} "
                             f"(the first at sample {(start or 0) + int(np.argmax(bad))})")
        b = Moments(name=self.name)
        b.n = x.size
        b.mean = float(x.mean())
        d = x - b.mean
        d2 = d * d
        b.m2, b.m3, b.m4 = float(d2.sum()), float(np.dot(d2, d)), float(np.dot(d2, d2))
        b.min, b.max = float(x.min()), float(x.max())
        return self.merge(b)

    def merge(self, other: "Moments") -> "Moments":
        """Combine with the state of other blocks (Pébay 2008, see the class docstring)."""
        if other.n == 0:
            return self
        if self.n == 0:
            self.n, self.mean, self.m2, self.m3, self.m4 = other.n, other.mean, other.m2, other.m3, other.m4
            self.min, self.max = other.min, other.max
            return self
        na, nb = float(self.n), float(other.n)
        n = na + nb
        d = other.mean - self.mean
        dn = d / n
        m2 = self.m2 + other.m2 + d * dn * na * nb
        m3 = (self.m3 + other.m3 + d * dn * dn * na * nb * (na - nb)
              + 3.0 * dn * (na * other.m2 - nb * self.m2))
        m4 = (self.m4 + other.m4 + d * dn * dn * dn * na * nb * (na * na - na * nb + nb * nb)
              + 6.0 * dn * dn * (na * na * other.m2 + nb * nb * self.m2)
              + 4.0 * dn * (na * other.m3 - nb * self.m3))
        self.mean = self.mean + d * nb / n
        self.m2, self.m3, self.m4 = m2, m3, m4
        self.n += other.n
        self.min, self.max = min(self.min, other.min), max(self.max, other.max)
        return self

    def result(self) -> dict:
        """The dict of :func:`rigpipe.signal.metrics.summary` (mean, rms, std, peak_to_peak,
        kurtosis, crest_factor, n)."""
        if self.n == 0:
            raise InputError(f"{self.name}: empty signal")
        var = self.m2 / self.n
        r = math.sqrt(var)
        peak = max(self.max - self.mean, self.mean - self.min)
        return {"mean": self.mean, "rms": r, "std": r, "peak_to_peak": self.max - self.min,
                "kurtosis": self.n * self.m4 / self.m2 ** 2 if self.m2 > 0 else float("nan"),
                "crest_factor": peak / r if r > 0 else float("nan"), "n": int(self.n)}


# --------------------------------------------------------------------------- segments
def _check_segments(segments, name: str) -> list[tuple[int, float]]:
    """Validated ``[start, stop)`` ranges (stop ``math.inf`` for an open last segment)."""
    if segments is None:
        return [(0, math.inf)]
    if isinstance(segments, (int, np.integer)):
        segments = [(0, int(segments))]
    out, prev = [], 0
    for i, (a, b) in enumerate(segments):
        b = math.inf if b is None else int(b)
        a = int(a)
        if a < prev or not b > a or (b == math.inf and i != len(segments) - 1):
            raise InputError(f"{name}: segment {i} = [{a}, {b}) is not a sorted, disjoint range "
                             f"(only the last may be open)")
        out.append((a, b))
        prev = b
    if not out:
        raise InputError(f"{name}: no segments")
    return out


def _overlapping(segs, lo: int, hi: int):
    """(index, start, stop) of the segments meeting [lo, hi)."""
    for i, (a, b) in enumerate(segs):
        if a < hi and b > lo:
            yield i, a, b


# --------------------------------------------------------------------------- Welch
class Welch:
    """Welch's averaged periodogram (:func:`rigpipe.signal.spectra.welch_segments`) of a record
    taken block by block.

    The windows lie on each segment's own lattice ``a + k·step`` (a: the segment's first sample;
    ``spectra.welch_lattice``), exactly where the whole-record function puts them, and each is
    computed by :func:`scipy.signal.welch` itself (one window per row), so a window seen in a block
    gives the same periodogram as in the whole record. A block must hold
    ``needs_overlap_samples`` (n_perseg − 1) samples beyond the window starts it owns.

    Averaging:

    - ``"mean"`` (the chain's default): running sum of the window periodograms and their count —
      exact, memory one spectrum;
    - ``"median"``: a median cannot be combined from partial medians, so the window periodograms
      themselves are kept (``max_median_bytes``, default 256 MB; beyond it an InputError that
      says to use mean averaging) and the result is exactly the whole-record one: per segment the
      median with scipy's bias correction, combined weighted by the number of windows.
    """

    def __init__(self, fs: float, resolution_hz: float, *, window: str, overlap: float = 0.5,
                 average: str = "mean", scaling: str = "density", segments=None, name: str = "signal",
                 max_median_bytes: float = 256e6):
        if not resolution_hz > 0:
            raise InputError(f"{name}: frequency resolution {resolution_hz} Hz must be > 0")
        if average not in ("mean", "median"):
            raise InputError(f"{name}: averaging {average!r} is not one of mean, median")
        if not 0 <= overlap < 1:
            raise InputError(f"{name}: overlap {overlap} must be in [0, 1)")
        self.fs, self.resolution_hz, self.window, self.overlap = float(fs), float(resolution_hz), window, overlap
        self.average, self.scaling, self.name = average, scaling, name
        self.max_median_bytes = float(max_median_bytes)
        self.nperseg, self.noverlap, self.step = spectra.welch_lattice(fs, resolution_hz, overlap)
        self.segments = _check_segments(segments, name)
        self.freqs: np.ndarray | None = None
        self._sum: dict[int, np.ndarray] = {}          # segment -> Σ periodograms (mean)
        self._rows: dict[int, list[np.ndarray]] = {}   # segment -> per-window periodograms (median)
        self._starts: dict[int, set[int]] = {}         # segment -> window starts counted
        self._extent: dict[int, list[int]] = {}        # segment -> [first, last + 1] sample seen

    @property
    def needs_overlap_samples(self) -> int:
        """Samples a block must hold beyond the last window start it owns (n_perseg − 1)."""
        return self.nperseg - 1

    def _config(self):
        return (self.fs, self.nperseg, self.noverlap, self.window, self.average, self.scaling, self.segments)

    def add(self, x: np.ndarray, start: int = 0, *, own: tuple[int, int] | None = None) -> "Welch":
        """Take block ``x`` whose first sample is record sample ``start`` (see module docstring
        for ``own``)."""
        x = np.asarray(x, dtype=np.float64)
        start = int(start)
        end = start + x.size
        for i, a, b in _overlapping(self.segments, start, end):
            ext = self._extent.setdefault(i, [max(a, start), min(b, end)])
            ext[0], ext[1] = min(ext[0], max(a, start)), max(ext[1], min(b, end))
            lo = max(a, start) if own is None else max(a, start, int(own[0]))
            hi_start = min(b, end) - self.nperseg          # last start whose window fits
            if own is not None:
                hi_start = min(hi_start, int(own[1]) - 1)
            k = np.arange(-(-(lo - a) // self.step), (hi_start - a) // self.step + 1, dtype=np.int64)
            if k.size == 0:
                continue
            w = a + k * self.step
            seen = self._starts.setdefault(i, set())
            if own is None:
                w = np.array([s for s in w.tolist() if s not in seen], dtype=np.int64)
                if w.size == 0:
                    continue
            elif seen.intersection(w.tolist()):
                raise ValueError(f"{self.name}: Welch windows counted twice (owned ranges overlap at "
                                 f"sample {min(seen.intersection(w.tolist()))})")
            p = self._periodograms(x, w - start)
            seen.update(w.tolist())
            if self.average == "mean":
                s = p.sum(axis=0)
                self._sum[i] = self._sum[i] + s if i in self._sum else s
            else:
                self._rows.setdefault(i, []).append(p)
                self._check_median_memory()
        return self

    def _periodograms(self, x: np.ndarray, offsets: np.ndarray) -> np.ndarray:
        """One periodogram per window (rows), by scipy.signal.welch on the windows as rows."""
        view = np.lib.stride_tricks.sliding_window_view(x, self.nperseg)
        f, p = signal.welch(view[offsets], fs=self.fs, window=self.window, nperseg=self.nperseg, noverlap=0,
                            detrend="constant", scaling=self.scaling, average="mean", axis=-1)
        if self.freqs is None:
            self.freqs = f
        return np.atleast_2d(p)

    def _check_median_memory(self):
        nbytes = sum(r.nbytes for rows in self._rows.values() for r in rows)
        if nbytes > self.max_median_bytes:
            raise InputError(f"{self.name}: median Welch averaging keeps every window's spectrum and this "
                             f"record needs more than {self.max_median_bytes / 1e6:.0f} MB of them; use mean "
                             f"averaging (processing chain averaging = \"mean\") for a record this long")

    def merge(self, other: "Welch") -> "Welch":
        """Add the windows another accumulator (same parameters) counted; ValueError on a window
        counted by both."""
        if self._config() != other._config():
            raise ValueError(f"{self.name}: cannot merge Welch accumulators with different parameters")
        for i, s in other._starts.items():
            mine = self._starts.setdefault(i, set())
            if mine & s:
                raise ValueError(f"{self.name}: Welch windows counted twice (both accumulators hold the "
                                 f"window at sample {min(mine & s)})")
            mine |= s
        for i, s in other._sum.items():
            self._sum[i] = self._sum[i] + s if i in self._sum else s.copy()
        for i, rows in other._rows.items():
            self._rows.setdefault(i, []).extend(rows)
        self._check_median_memory()
        for i, (lo, hi) in other._extent.items():
            ext = self._extent.setdefault(i, [lo, hi])
            ext[0], ext[1] = min(ext[0], lo), max(ext[1], hi)
        if self.freqs is None:
            self.freqs = other.freqs
        return self

    def window_count(self) -> int:
        """Windows counted so far."""
        return sum(len(s) for s in self._starts.values())

    def _check(self):
        for i, (a, b) in enumerate(self.segments):
            stop = b if b != math.inf else (self._extent[i][1] if i in self._extent else a)
            if i in self._extent and self._extent[i][0] > a:
                raise ValueError(f"{self.name}: segment {i} [{a}, {stop}): no block held samples before "
                                 f"{self._extent[i][0]}")
            n = int(stop - a)
            want = a + self.step * np.arange(1 + (n - self.nperseg) // self.step) if n >= self.nperseg else []
            got = self._starts.get(i, set())
            missing = [int(s) for s in want if int(s) not in got]
            if missing or len(got) != len(want):
                raise ValueError(f"{self.name}: {len(missing)} Welch window(s) of segment {i} not counted, the "
                                 f"first at sample {missing[0] if missing else '?'}: blocks must carry "
                                 f"{self.needs_overlap_samples} samples of overlap beyond what they own")

    def result(self, *, check: bool = True) -> tuple[np.ndarray, np.ndarray]:
        """(frequencies, Welch average): ``spectra.welch_segments`` of the whole record.

        ``check``: every window of every segment counted once (segments of unknown length end at
        the last sample seen). No window at all is the whole-record function's InputError."""
        counts = {i: len(s) for i, s in self._starts.items() if s}
        if not counts:
            longest = max([int(min(b, self._extent[i][1]) - a) if i in self._extent else
                           (0 if b == math.inf else int(b - a)) for i, (a, b) in enumerate(self.segments)])
            spectra.segment_length(self.fs, self.resolution_hz, longest, name=self.name)
            raise InputError(f"{self.name}: no Welch window in the record")
        if check:
            self._check()
        if self.average == "mean":
            parts = [(self._sum[i] / counts[i], counts[i]) for i in sorted(counts)]
        else:
            parts = []
            for i in sorted(counts):
                rows = np.concatenate(self._rows[i], axis=0)
                parts.append((np.median(rows, axis=0) / _median_bias(rows.shape[0]), rows.shape[0]))
        if len(parts) == 1:
            return self.freqs, parts[0][0]
        return self.freqs, sum(p * k for p, k in parts) / sum(k for _, k in parts)


def _median_bias(n: int) -> float:
    """Bias of the median of n χ²₂ periodogram values relative to their mean, as
    :func:`scipy.signal.welch` divides by it (1 + Σ_{k=1}^{(n−1)/2} (1/(2k+1) − 1/(2k)))."""
    ii_2 = 2 * np.arange(1.0, (n - 1) // 2 + 1)
    return 1 + np.sum(1.0 / (ii_2 + 1) - 1.0 / ii_2)


class AmplitudeSpectrum(Welch):
    """Accumulating :func:`rigpipe.signal.spectra.amplitude_spectrum` (flat-top, peak amplitude
    √(2·P) of the Welch power spectrum)."""

    def __init__(self, fs: float, resolution_hz: float, *, window: str = "flattop", overlap: float = 0.5,
                 average: str = "mean", segments=None, name: str = "signal", max_median_bytes: float = 256e6):
        super().__init__(fs, resolution_hz, window=window, overlap=overlap, average=average, scaling="spectrum",
                         segments=segments, name=name, max_median_bytes=max_median_bytes)

    def result(self, *, check: bool = True) -> tuple[np.ndarray, np.ndarray]:
        f, p = super().result(check=check)
        return f, np.sqrt(2.0 * p)


class PSD(Welch):
    """Accumulating :func:`rigpipe.signal.spectra.psd` (Hann, one-sided density, unit²/Hz)."""

    def __init__(self, fs: float, resolution_hz: float, *, window: str = "hann", overlap: float = 0.5,
                 average: str = "mean", segments=None, name: str = "signal", max_median_bytes: float = 256e6):
        super().__init__(fs, resolution_hz, window=window, overlap=overlap, average=average, scaling="density",
                         segments=segments, name=name, max_median_bytes=max_median_bytes)


def mesh_harmonics(amplitude: AmplitudeSpectrum, mesh_hz: float, n_harmonics: int, **kw) -> list[dict]:
    """:func:`rigpipe.signal.spectra.mesh_harmonics` of an accumulated amplitude spectrum (same
    keyword arguments: shaft_hz, n_sidebands, search_bins, max_hz)."""
    f, amp = amplitude.result()
    return spectra.mesh_harmonics(f, amp, mesh_hz, n_harmonics, **kw)


def noise_floor(psd: PSD, moments: Moments, mesh_hz: float, cutoff_hz: float, **kw) -> dict:
    """``empirical`` noise RMS (:func:`rigpipe.signal.noise.empirical_floor` of the accumulated
    PSD; keyword arguments as there) and ``snr_db`` against the accumulated RMS
    (:func:`rigpipe.signal.noise.snr_db`)."""
    f, p = psd.result()
    emp = noise.empirical_floor(f, p, mesh_hz, cutoff_hz, **kw)
    return {"empirical": emp, "snr_db": noise.snr_db(moments.result()["rms"], emp)}
