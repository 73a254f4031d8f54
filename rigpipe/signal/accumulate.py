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
        # elementwise products + numpy's pairwise sum (not BLAS dot: threaded, slow when cores are shared)
        b.m2, b.m3, b.m4 = float(d2.sum()), float((d2 * d).sum()), float((d2 * d2).sum())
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
    ``spectra.welch_lattice``), exactly where the whole-record function puts them, and each
    window's periodogram is computed by :func:`scipy.signal.welch` itself (windows as rows,
    batched up to ``batch_bytes``, default 8 MB, per call), so a window seen in a block gives bit
    for bit the periodogram it has in the whole record. A block must hold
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
                 max_median_bytes: float = 256e6, batch_bytes: float = 8e6):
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
        self._pending: dict[int, list[np.ndarray]] = {}  # segment -> windows waiting for a batch
        self.batch_windows = max(1, int(batch_bytes // (8 * self.nperseg)))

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
            seen.update(w.tolist())
            self._queue(i, np.lib.stride_tricks.sliding_window_view(x, self.nperseg)[w - start])
        return self

    def _periodograms(self, windows: np.ndarray) -> np.ndarray:
        """One periodogram per window (rows), by :func:`scipy.signal.welch` itself on the windows as
        rows (its arithmetic, bit for bit, for each window)."""
        f, p = signal.welch(windows, fs=self.fs, window=self.window, nperseg=self.nperseg, noverlap=0,
                            detrend="constant", scaling=self.scaling, average="mean", axis=-1)
        if self.freqs is None:
            self.freqs = f
        return np.atleast_2d(p)

    def _queue(self, i: int, windows: np.ndarray):
        """Windows wait in a bounded batch (``batch_windows``) so that scipy.signal.welch, whose
        per-call set-up costs as much as a few windows' FFTs, is called once per batch."""
        q = self._pending.setdefault(i, [])
        q.append(windows)
        if self.average == "median":
            self._check_median_memory()
        if sum(w.shape[0] for w in q) >= self.batch_windows:
            self._flush(i)

    def _flush(self, i: int | None = None):
        for k in ([i] if i is not None else list(self._pending)):
            q = self._pending.pop(k, [])
            if not q:
                continue
            p = self._periodograms(np.concatenate(q, axis=0))
            if self.average == "mean":
                s = p.sum(axis=0)
                self._sum[k] = self._sum[k] + s if k in self._sum else s
            else:
                self._rows.setdefault(k, []).append(p)
                self._check_median_memory()

    def _check_median_memory(self):
        nfreq = self.nperseg // 2 + 1
        nbytes = 8 * nfreq * (sum(r.shape[0] for rows in self._rows.values() for r in rows)
                              + sum(w.shape[0] for q in self._pending.values() for w in q))
        if nbytes > self.max_median_bytes:
            raise InputError(f"{self.name}: median Welch averaging keeps every window's spectrum and this "
                             f"record needs more than {self.max_median_bytes / 1e6:.0f} MB of them; use mean "
                             f"averaging (processing chain averaging = \"mean\") for a record this long")

    def merge(self, other: "Welch") -> "Welch":
        """Add the windows another accumulator (same parameters) counted; ValueError on a window
        counted by both."""
        if self._config() != other._config():
            raise ValueError(f"{self.name}: cannot merge Welch accumulators with different parameters")
        self._flush()
        other._flush()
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
        self._flush()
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
                 average: str = "mean", segments=None, name: str = "signal", max_median_bytes: float = 256e6,
                 batch_bytes: float = 8e6):
        super().__init__(fs, resolution_hz, window=window, overlap=overlap, average=average, scaling="spectrum",
                         segments=segments, name=name, max_median_bytes=max_median_bytes, batch_bytes=batch_bytes)

    def result(self, *, check: bool = True) -> tuple[np.ndarray, np.ndarray]:
        f, p = super().result(check=check)
        return f, np.sqrt(2.0 * p)


class PSD(Welch):
    """Accumulating :func:`rigpipe.signal.spectra.psd` (Hann, one-sided density, unit²/Hz)."""

    def __init__(self, fs: float, resolution_hz: float, *, window: str = "hann", overlap: float = 0.5,
                 average: str = "mean", segments=None, name: str = "signal", max_median_bytes: float = 256e6,
                 batch_bytes: float = 8e6):
        super().__init__(fs, resolution_hz, window=window, overlap=overlap, average=average, scaling="density",
                         segments=segments, name=name, max_median_bytes=max_median_bytes, batch_bytes=batch_bytes)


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


# --------------------------------------------------------------------------- revolutions (TSA, orders)
def _block_revolutions(x, angle, start, segs, m0s, samples_per_rev, name):
    """The whole revolutions of one block that equal the whole record's, segment by segment.

    For each segment ``i`` meeting the block yields ``(i, m, xt, first, at_start, at_end, m_lo, m_hi)``:
    ``m`` the absolute revolution numbers (θ from 2π·m) that this block computes exactly as
    :func:`rigpipe.signal.resample.angle_positions` + :func:`~rigpipe.signal.resample.sample_at`
    on the whole segment would, ``xt`` their angle-domain samples (rows), ``first`` the record index
    of the first sample each revolution uses (its first 4-point stencil; for ownership),
    ``m_lo``/``m_hi`` the revolutions the segment has (known for the segment's first/last block).

    Bit-for-bit equality: the angles come from ``resample.revolution_angles`` (a function of (m, k)
    only); the positions are interpolated against segment-relative sample numbers (the same
    floats as the whole segment's); a revolution is kept only when every 4-point stencil of
    ``sample_at`` lies in the block with the same end clipping as in the whole segment."""
    x = np.asarray(x, dtype=np.float64)
    angle = np.asarray(angle, dtype=np.float64)
    if angle.shape != x.shape:
        raise InputError(f"{name}: {x.size} samples but {angle.size} shaft angles in the block at sample {start}")
    end = start + x.size
    for i, a, b in _overlapping(segs, start, end):
        s0, s1 = max(a, start), min(b, end)
        if s1 - s0 < 4:
            continue
        xs, an = x[s0 - start:s1 - start], angle[s0 - start:s1 - start]
        if np.any(np.diff(an) <= 0):
            raise InputError(f"{name}: shaft angle not increasing in the block at sample {start}; cannot "
                             f"resample to the angle domain")
        off, n_seg = s0 - a, int(b - a)
        at_start, at_end = s0 == a, s1 == b
        m_lo = math.ceil(an[0] / _TWO_PI)
        if not at_start and m_lo * _TWO_PI < an[0]:
            m_lo += 1                     # (rounding) θ before the block's first sample: an earlier block's
        m0 = m0s.get(i, m_lo)
        m_hi = m0 + int(math.floor((an[-1] - m0 * _TWO_PI) / _TWO_PI))
        if m_hi <= m_lo:
            yield i, np.zeros(0, np.int64), np.zeros((0, samples_per_rev)), np.zeros(0, np.int64), \
                at_start, at_end, m_lo, m_hi
            continue
        theta = resample.revolution_angles(m_lo, m_hi - m_lo, samples_per_rev)
        pos = np.interp(theta, an, np.arange(off, off + an.size, dtype=np.float64))
        ig = np.floor(pos).astype(np.int64)
        same = np.clip(ig, 1, n_seg - 3) == np.clip(ig - off, 1, an.size - 3) + off
        ok = same.reshape(-1, samples_per_rev).all(axis=1)
        m = np.arange(m_lo, m_hi, dtype=np.int64)[ok]
        p = pos.reshape(-1, samples_per_rev)[ok]
        xt = resample.sample_at(xs, p.ravel() - off).reshape(-1, samples_per_rev)
        first = a + np.clip(np.floor(p[:, 0]).astype(np.int64), 1, n_seg - 3) - 1     # its stencil's first sample
        yield i, m, xt, first, at_start, at_end, m_lo, m_hi


class _Revolutions:
    """Shared state of the per-revolution accumulators: segments, the revolutions counted, and
    each segment's first and last revolution (from its first and last block)."""

    def __init__(self, samples_per_rev: int, segments, name: str):
        if int(samples_per_rev) < 4:
            raise InputError(f"{name}: {samples_per_rev} samples per revolution; need at least 4")
        self.samples_per_rev, self.name = int(samples_per_rev), name
        self.segments = _check_segments(segments, name)
        if self.segments[-1][1] == math.inf:
            raise InputError(f"{name}: the angle domain needs every segment's length (the last revolution "
                             f"is interpolated with the end clipping of the whole segment)")
        self._revs: dict[int, set[int]] = {}
        self._m0: dict[int, int] = {}
        self._mend: dict[int, int] = {}

    def _take(self, x, angle, start, own):
        """[(segment, revolution numbers, angle-domain rows, counted here)] of one block: every
        revolution the block computes exactly, and which of them it counts (ownership applied)."""
        out = []
        for i, m, xt, first, at_start, at_end, m_lo, m_hi in _block_revolutions(
                x, angle, int(start), self.segments, self._m0, self.samples_per_rev, self.name):
            if at_start:
                self._m0[i] = m_lo
            if at_end:
                self._mend[i] = m_hi
            seen = self._revs.setdefault(i, set())
            if own is None:
                keep = np.array([r not in seen for r in m.tolist()], dtype=bool)
            else:
                keep = (first >= int(own[0])) & (first < int(own[1]))
                dup = seen.intersection(m[keep].tolist())
                if dup:
                    raise ValueError(f"{self.name}: revolution {min(dup)} counted twice (owned ranges overlap)")
            seen.update(m[keep].tolist())
            out.append((i, m, xt, keep))
        return out

    def _merge_revs(self, other):
        if (self.samples_per_rev, self.segments) != (other.samples_per_rev, other.segments):
            raise ValueError(f"{self.name}: cannot merge revolution accumulators with different parameters")
        for i, s in other._revs.items():
            mine = self._revs.setdefault(i, set())
            if mine & s:
                raise ValueError(f"{self.name}: revolution {min(mine & s)} counted by both accumulators")
            mine |= s
        self._m0.update(other._m0)
        self._mend.update(other._mend)

    def _check(self):
        for i, (a, b) in enumerate(self.segments):
            if i not in self._m0 or i not in self._mend:
                raise ValueError(f"{self.name}: segment {i} [{a}, {b}): no block held its "
                                 f"{'first' if i not in self._m0 else 'last'} sample")
            want = set(range(self._m0[i], self._mend[i]))
            got = self._revs.get(i, set())
            if got != want:
                miss = sorted(want - got)
                raise ValueError(f"{self.name}: segment {i}: {len(miss)} revolution(s) not counted"
                                 f"{f', the first {miss[0]}' if miss else ''} (blocks must carry "
                                 f"a revolution and 4 samples of overlap beyond what they own)")


class TSA(_Revolutions):
    """Time-synchronous average (:func:`rigpipe.signal.spectra.tsa` of the angle-domain record that
    ``resample.angle_positions`` + ``sample_at`` give per segment, as :func:`rigpipe.derive.derive`
    builds it), accumulated revolution by revolution:

        TSA(θ_k) = (1/R) Σ_r x(θ_k + 2π r)   (McFadden, Mech. Syst. Signal Process. 1, 1987)

    as a running sum per angular position and the revolution count R. Revolution m is the
    shaft angle [2π·m, 2π·(m + 1)); a block computes the revolutions lying whole in it (with the
    interpolation stencil), so blocks must overlap by one revolution plus 4 samples.
    ``segments``: the record's contiguous segments (an int n for one of n samples; every
    length must be known)."""

    def __init__(self, samples_per_rev: int, segments, *, name: str = "signal"):
        super().__init__(samples_per_rev, segments, name)
        self._sum = np.zeros(self.samples_per_rev)
        self.revolutions = 0

    def add(self, x: np.ndarray, angle: np.ndarray, start: int = 0, *,
            own: tuple[int, int] | None = None) -> "TSA":
        """Take block ``x`` with its shaft angle ``angle`` (rad, increasing), first sample = record
        sample ``start``; ``own``: count only the revolutions whose first sample used (the first
        interpolation stencil's, one before the revolution's start) lies in [own[0], own[1])."""
        for _, _, xt, keep in self._take(x, angle, start, own):
            if keep.any():
                self._sum += xt[keep].sum(axis=0)
                self.revolutions += int(keep.sum())
        return self

    def merge(self, other: "TSA") -> "TSA":
        self._merge_revs(other)
        self._sum += other._sum
        self.revolutions += other.revolutions
        return self

    @property
    def theta(self) -> np.ndarray:
        """Angle of each TSA sample within the revolution (rad)."""
        return np.arange(self.samples_per_rev) * (_TWO_PI / self.samples_per_rev)

    def result(self, *, check: bool = True) -> tuple[np.ndarray, int]:
        """(average over one revolution, R), as ``spectra.tsa``; R < 2 is its InputError."""
        if self.revolutions < 2:
            raise InputError(f"{self.name}: {self.revolutions} whole revolution(s); a synchronous average "
                             f"needs at least 2")
        if check:
            self._check()
        return self._sum / self.revolutions, self.revolutions


class OrderSpectrum(_Revolutions):
    """:func:`rigpipe.signal.spectra.order_spectrum` of the angle-domain record (per segment, as
    :func:`rigpipe.derive.derive` builds it), accumulated: the angle-domain samples of each block's
    whole revolutions go into a Welch accumulator per segment whose window lattice starts at the
    segment's first whole revolution m₀ — so the segment's first block (or ``first_angle``, the
    angle of its first sample) must be known before a later block of that segment is added.

    Blocks must overlap by ``needs_overlap_revolutions`` revolutions (+ 4 samples) beyond the
    revolutions they own. Mean Welch averaging (order_spectrum's); ``batch_bytes`` as in :class:`Welch`."""

    def __init__(self, samples_per_rev: int, resolution_orders: float = 0.25, segments=None, *,
                 window: str = "flattop", name: str = "signal", batch_bytes: float = 8e6):
        super().__init__(samples_per_rev, segments, name)
        self.resolution_orders, self.window, self.batch_bytes = float(resolution_orders), window, batch_bytes
        self._welch: dict[int, Welch] = {}

    def _new_welch(self) -> Welch:
        return Welch(float(self.samples_per_rev), self.resolution_orders, window=self.window,
                     scaling="spectrum", segments=None, name=self.name, batch_bytes=self.batch_bytes)

    @property
    def needs_overlap_revolutions(self) -> int:
        """Whole revolutions a block must hold beyond the last revolution it owns."""
        return 1 + math.ceil((self._new_welch().nperseg - 1) / self.samples_per_rev)

    def add(self, x: np.ndarray, angle: np.ndarray, start: int = 0, *, own: tuple[int, int] | None = None,
            first_angle: float | None = None) -> "OrderSpectrum":
        """Take block ``x`` with shaft angle ``angle``, first sample = record sample ``start``;
        ``own`` as in :class:`TSA` (the Welch windows starting in an owned revolution are this
        block's); ``first_angle``: the angle at the first sample of the segment the block starts
        in, when that segment's first block has not been added to this accumulator."""
        start = int(start)
        if first_angle is not None:                      # for the segment the block starts in
            for i, _, _ in _overlapping(self.segments, start, start + 1):
                self._m0.setdefault(i, math.ceil(float(first_angle) / _TWO_PI))
        spr = self.samples_per_rev
        for i, m, xt, keep in self._take(x, angle, start, own):
            if m.size == 0:
                continue
            if i not in self._m0:
                raise ValueError(f"{self.name}: the block at sample {start} needs its segment's first revolution: "
                                 f"add the segment's first block first or pass first_angle=")
            w = self._welch.setdefault(i, self._new_welch())
            owned = m[keep]
            for run in np.split(np.arange(m.size), np.flatnonzero(np.diff(m) != 1) + 1):
                j0 = (int(m[run[0]]) - self._m0[i]) * spr
                if own is None:
                    w.add(xt[run].ravel(), j0)
                elif owned.size:
                    w.add(xt[run].ravel(), j0, own=((int(owned[0]) - self._m0[i]) * spr,
                                                    (int(owned[-1]) + 1 - self._m0[i]) * spr))
        return self

    def merge(self, other: "OrderSpectrum") -> "OrderSpectrum":
        self._merge_revs(other)
        for i, w in other._welch.items():
            if i in self._welch:
                self._welch[i].merge(w)
            else:
                self._welch[i] = w
        return self

    def result(self, *, check: bool = True) -> tuple[np.ndarray, np.ndarray]:
        """(orders, peak amplitude): ``spectra.order_spectrum`` of the whole angle-domain record."""
        if check:
            self._check()
        if not any(len(r) for r in self._revs.values()):
            raise InputError(f"{self.name}: less than one whole revolution in every segment for angle-domain "
                             f"resampling")
        parts = []
        longest = 0
        for i in sorted(self._welch):
            w = self._welch[i]
            longest = max(longest, len(self._revs.get(i, ())) * self.samples_per_rev)
            if w.window_count():
                f, p = w.result(check=check)
                parts.append((p, w.window_count()))
        if not parts:
            spectra.segment_length(float(self.samples_per_rev), self.resolution_orders, longest, name=self.name)
        p = parts[0][0] if len(parts) == 1 else sum(p * k for p, k in parts) / sum(k for _, k in parts)
        return f, np.sqrt(2.0 * p)


# --------------------------------------------------------------------------- speed bins
def speed_bin_edges(bins: int | np.ndarray, speed_min: float, speed_max: float) -> np.ndarray:
    """Bin edges of :func:`rigpipe.signal.metrics.speed_binned_rms` for a speed range: with
    ``bins`` an int, ``numpy.histogram_bin_edges`` over [speed_min, speed_max] — the whole-record
    edges when these are the record's speed extremes (e.g. ``Moments`` of the speed, a first
    pass); explicit edges are returned as they are."""
    if np.isscalar(bins):
        return np.histogram_bin_edges(np.array([speed_min, speed_max], dtype=np.float64), bins=int(bins))
    return np.asarray(bins, dtype=np.float64)


class SpeedBinnedRMS:
    """:func:`rigpipe.signal.metrics.speed_binned_rms` accumulated: per speed bin the count, the
    mean and M₂ = Σ (x − x̄_bin)², combined exactly (Chan, Golub & LeVeque 1979; Pébay 2008
    eq. (2.1)); ``edges`` fixed up front (:func:`speed_bin_edges`). Samples are independent, so
    blocks must not overlap (pass the owned part)."""

    def __init__(self, edges: np.ndarray, *, name: str = "signal"):
        self.edges = np.asarray(edges, dtype=np.float64)
        if self.edges.ndim != 1 or self.edges.size < 2 or np.any(np.diff(self.edges) <= 0):
            raise InputError(f"{name}: speed bin edges must be ≥ 2 increasing values")
        self.name = name
        nb = self.edges.size - 1
        self.count = np.zeros(nb, dtype=np.int64)
        self.mean = np.zeros(nb)
        self.m2 = np.zeros(nb)

    def add(self, x: np.ndarray, speed: np.ndarray) -> "SpeedBinnedRMS":
        """Take one block of signal ``x`` and the reference ``speed`` at the same samples."""
        x = np.asarray(x, dtype=np.float64)
        s = np.asarray(speed, dtype=np.float64)
        if x.shape != s.shape:
            raise InputError(f"{self.name}: {x.size} samples but {s.size} speed values")
        nb = self.edges.size - 1
        k = np.clip(np.searchsorted(self.edges, s, side="right") - 1, 0, nb - 1)
        cnt = np.bincount(k, minlength=nb)
        with np.errstate(invalid="ignore", divide="ignore"):
            mean = np.where(cnt > 0, np.bincount(k, weights=x, minlength=nb) / cnt, 0.0)
        d = x - mean[k]
        other = SpeedBinnedRMS(self.edges, name=self.name)
        other.count, other.mean, other.m2 = cnt, mean, np.bincount(k, weights=d * d, minlength=nb)
        return self.merge(other)

    def merge(self, other: "SpeedBinnedRMS") -> "SpeedBinnedRMS":
        if not np.array_equal(self.edges, other.edges):
            raise ValueError(f"{self.name}: cannot merge speed bins with different edges")
        na, nb_ = self.count.astype(np.float64), other.count.astype(np.float64)
        n = na + nb_
        with np.errstate(invalid="ignore", divide="ignore"):
            d = other.mean - self.mean
            mean = np.where(n > 0, self.mean + d * np.where(n > 0, nb_ / n, 0.0), 0.0)
            m2 = self.m2 + other.m2 + np.where(n > 0, d * d * na * nb_ / n, 0.0)
        self.count, self.mean, self.m2 = self.count + other.count, mean, m2
        return self

    def result(self) -> dict:
        """The dict of ``metrics.speed_binned_rms`` (speed_lo, speed_hi, mean, rms, count)."""
        c = self.count
        with np.errstate(invalid="ignore", divide="ignore"):
            r = np.sqrt(self.m2 / c)
        return {"speed_lo": self.edges[:-1], "speed_hi": self.edges[1:], "mean": np.where(c > 0, self.mean, np.nan),
                "rms": np.where(c > 0, r, np.nan), "count": c.copy()}


# --------------------------------------------------------------------------- metrics over time
def _mesh_basis(phase: np.ndarray, harmonics: int) -> np.ndarray:
    """Columns 1, cos(kφ), sin(kφ) (k = 1..K) of the mesh-harmonic model."""
    kphi = phase[:, None] * np.arange(1, harmonics + 1, dtype=np.float64)[None, :]
    return np.concatenate((np.ones((phase.size, 1)), np.cos(kphi), np.sin(kphi)), axis=1)


class _Interval:
    """Sums of one analysis interval [lo, hi) of a coordinate u (time s, or revolutions): the
    Hann-weighted normal equations G = Σ w·bbᵀ, r = Σ w·b·x of the mesh-harmonic model per signal,
    the moments per signal, speed sums and the time span seen."""

    def __init__(self, lo: float, hi: float, harmonics: int):
        self.lo, self.hi, self.harmonics = lo, hi, harmonics
        p = 1 + 2 * harmonics
        self.G = np.zeros((p, p))
        self.r: dict[str, np.ndarray] = {}
        self.mom: dict[str, Moments] = {}
        self.speed: dict[str, list] = {}
        self.t_first, self.t_last, self.dt = math.inf, -math.inf, math.inf
        self.phi_min, self.phi_max = math.inf, -math.inf

    def add(self, u, t, signals, phase, speeds):
        w = 0.5 * (1.0 - np.cos(_TWO_PI * (u - self.lo) / (self.hi - self.lo)))
        B = _mesh_basis(phase, self.harmonics)
        Bw = B * w[:, None]
        self.G += Bw.T @ B
        for name, x in signals.items():
            self.r[name] = self.r.get(name, 0.0) + Bw.T @ x
            self.mom.setdefault(name, Moments(name=name)).add(x)
        for name, s in speeds.items():
            acc_ = self.speed.setdefault(name, [0.0, 0])
            acc_[0] += float(np.sum(s))
            acc_[1] += s.size
        self.t_first, self.t_last = min(self.t_first, float(t[0])), max(self.t_last, float(t[-1]))
        self.phi_min, self.phi_max = min(self.phi_min, float(phase.min())), max(self.phi_max, float(phase.max()))
        if t.size > 1:
            self.dt = min(self.dt, float(t[-1] - t[0]) / (t.size - 1))

    def merge(self, other: "_Interval"):
        self.G += other.G
        for name, r in other.r.items():
            self.r[name] = self.r.get(name, 0.0) + r
        for name, m in other.mom.items():
            self.mom.setdefault(name, Moments(name=name)).merge(m)
        for name, (s, n) in other.speed.items():
            acc_ = self.speed.setdefault(name, [0.0, 0])
            acc_[0] += s
            acc_[1] += n
        self.t_first, self.t_last = min(self.t_first, other.t_first), max(self.t_last, other.t_last)
        self.dt = min(self.dt, other.dt)
        self.phi_min, self.phi_max = min(self.phi_min, other.phi_min), max(self.phi_max, other.phi_max)

    def amplitudes(self) -> dict[str, np.ndarray] | None:
        """Harmonic amplitudes √(a_k² + b_k²) per signal, None when the interval holds less than
        one mesh period (or the fit is ill-conditioned)."""
        if not self.phi_max - self.phi_min >= _TWO_PI or np.linalg.cond(self.G) > 1e10:
            return None
        K = self.harmonics
        out = {}
        for name, r in self.r.items():
            c = np.linalg.solve(self.G, r)
            out[name] = np.hypot(c[1:1 + K], c[1 + K:])
        return out

    def row(self, scalar_means: dict | None = None) -> dict:
        dt = self.dt if self.dt != math.inf else 0.0
        t0, t1 = self.t_first, self.t_last + dt
        row = {"t_start_s": t0, "t_end_s": t1, "time_s": 0.5 * (t0 + t1)}
        for name, (s, n) in self.speed.items():
            row[name] = s / n if n else float("nan")
        for name, v in (scalar_means or {}).items():
            row[name if name.endswith("_mean") else f"{name}_mean"] = float(v)
        amps = self.amplitudes()
        for name, m in self.mom.items():
            row[f"{name}_rms"] = m.result()["rms"]
            for k in range(1, self.harmonics + 1):
                row[f"{name}_h{k}"] = float("nan") if amps is None else float(amps[name][k - 1])
        return row


def _trend_inputs(time_s, signals, mesh_hz, mesh_phase, speeds, name="trend"):
    t = np.asarray(time_s, dtype=np.float64)
    sig = {k: np.asarray(v, dtype=np.float64) for k, v in signals.items()}
    spd = {k: np.asarray(v, dtype=np.float64) for k, v in (speeds or {}).items()}
    for k, v in {**sig, **spd}.items():
        if v.shape != t.shape:
            raise InputError(f"{name}: {k} has {v.size} samples, time_s {t.size}")
        if not np.all(np.isfinite(v)):
            raise InputError(f"{name}: {k}: {int(np.sum(~np.isfinite(v)))} non-finite value(s)")
    if mesh_phase is not None:
        phase = np.asarray(mesh_phase, dtype=np.float64)
        if phase.shape != t.shape:
            raise InputError(f"{name}: mesh_phase has {phase.size} samples, time_s {t.size}")
    elif mesh_hz is not None and mesh_hz > 0:
        phase = _TWO_PI * float(mesh_hz) * t
    else:
        raise InputError(f"{name}: the mesh-harmonic amplitudes need mesh_hz (> 0) or mesh_phase")
    return t, sig, phase, spd


def trend_row(time_s: np.ndarray, signals: dict[str, np.ndarray], *, harmonics: int, mesh_hz: float | None = None,
              mesh_phase: np.ndarray | None = None, speeds: dict[str, np.ndarray] | None = None,
              scalar_means: dict[str, float] | None = None) -> dict:
    """One row of metrics over time (``trends.parquet``) for one interval of derived signals.

    Columns: ``t_start_s`` (first sample), ``t_end_s`` (last sample + one step), ``time_s`` (their
    centre), the mean of each of ``speeds`` under its own name (``pinion_speed_rpm``,
    ``gear_speed_rpm``), ``<sensor>_mean`` for each of ``scalar_means`` (passed in, SI), and per
    signal ``<signal>_rms`` (RMS of the fluctuation about the interval mean, metrics' convention)
    and ``<signal>_h<k>`` (amplitude of mesh harmonic k, unit of the signal).

    Harmonic amplitudes: Hann-weighted least-squares fit of x ≈ c₀ + Σ_k (a_k cos kφ + b_k sin kφ),
    A_k = √(a_k² + b_k²), with φ the mesh phase — ``mesh_phase`` (rad; e.g. z_p × pinion angle,
    which follows the speed) or 2π·mesh_hz·t. A tone at the model frequency is recovered exactly
    wherever it falls between DFT bins and with no leakage from the mean or the other fitted
    harmonics; unfitted lines Δ bins away (sidebands, Δ = Δf·T) leak as the Hann window's sidelobes,
    ≤ 1/(π·Δ·(Δ² − 1)) (Harris, "On the use of windows for harmonic analysis with the discrete
    Fourier transform", Proc. IEEE 66, 1978). An interval of less than one mesh period is an InputError."""
    t, sig, phase, spd = _trend_inputs(time_s, signals, mesh_hz, mesh_phase, speeds)
    if t.size < 2 + 2 * harmonics or not t[-1] > t[0]:
        raise InputError(f"trend: an interval of {t.size} sample(s) is too short for {harmonics} mesh harmonics")
    dt = (t[-1] - t[0]) / (t.size - 1)
    iv = _Interval(float(t[0]), float(t[-1] + dt), int(harmonics))
    iv.add(t, t, sig, phase, spd)
    if iv.amplitudes() is None:
        raise InputError(f"trend: the interval {t[0]:.6g}..{t[-1]:.6g} s holds less than one mesh period; "
                         f"harmonic amplitudes need a longer interval")
    return iv.row(scalar_means)


class Trends:
    """Metrics over time for a long record, block by block: one :func:`trend_row` per analysis
    interval on a fixed lattice — ``interval_s`` seconds of ``time_s`` (from the recording start,
    so intervals are the same whatever the blocks) or ``interval_revs`` revolutions of the
    reference shaft (``angle`` passed to :meth:`add`, intervals [2π·N·j, 2π·N·(j + 1))). Each
    interval keeps only its sums (normal equations, moments), so intervals may straddle blocks
    and workers (:meth:`merge`). Blocks must not overlap (pass the owned part); each interval's
    Hann weight is over its lattice interval, so the first and last (partial) intervals are fitted
    from the part present (``t_start_s``/``t_end_s`` say which). Scalar sensors are averaged per
    interval by :meth:`add_scalar`. Intervals whose fit is ill-conditioned (less than about one
    mesh period present) get NaN amplitudes, counted in ``result()``'s ``short_intervals``."""

    def __init__(self, harmonics: int, *, interval_s: float | None = None, interval_revs: float | None = None,
                 mesh_hz: float | None = None):
        if (interval_s is None) == (interval_revs is None):
            raise InputError("trends: give one of interval_s or interval_revs")
        length = interval_s if interval_s is not None else interval_revs
        if not length > 0:
            raise InputError(f"trends: interval {length} must be > 0")
        self.harmonics, self.mesh_hz = int(harmonics), mesh_hz
        self.by_revs = interval_revs is not None
        self.length = float(length)
        self._iv: dict[int, _Interval] = {}
        self._scalars: dict[int, dict[str, list]] = {}

    def _coord(self, t, angle):
        if not self.by_revs:
            return t
        if angle is None:
            raise InputError("trends: intervals of revolutions need the reference shaft angle")
        return np.asarray(angle, dtype=np.float64) / _TWO_PI

    def add(self, time_s: np.ndarray, signals: dict[str, np.ndarray], *, mesh_phase: np.ndarray | None = None,
            speeds: dict[str, np.ndarray] | None = None, angle: np.ndarray | None = None) -> "Trends":
        """Take one block (times s since the recording origin, signals, optional mesh phase — else
        2π·mesh_hz·t —, speeds, and the shaft angle for intervals of revolutions)."""
        t, sig, phase, spd = _trend_inputs(time_s, signals, self.mesh_hz, mesh_phase, speeds)
        u = self._coord(t, angle)
        if t.size == 0:
            return self
        j = np.floor(u / self.length).astype(np.int64)
        cuts = np.flatnonzero(np.diff(j)) + 1
        for a, b in zip(np.concatenate(([0], cuts)), np.concatenate((cuts, [t.size]))):
            k = int(j[a])
            iv = self._iv.setdefault(k, _Interval(k * self.length, (k + 1) * self.length, self.harmonics))
            iv.add(u[a:b], t[a:b], {n: x[a:b] for n, x in sig.items()}, phase[a:b],
                   {n: s[a:b] for n, s in spd.items()})
        return self

    def add_scalar(self, name: str, time_s: np.ndarray, values: np.ndarray, *,
                   angle: np.ndarray | None = None) -> "Trends":
        """Samples of a scalar sensor (SI) at their own times; averaged per interval as ``<name>_mean``
        (for intervals of revolutions, ``angle`` is the reference shaft angle at those times)."""
        t = np.asarray(time_s, dtype=np.float64)
        v = np.asarray(values, dtype=np.float64)
        ok = np.isfinite(v)
        j = np.floor(self._coord(t, angle)[ok] / self.length).astype(np.int64)
        keys, inv = np.unique(j, return_inverse=True)
        sums = np.bincount(inv, weights=v[ok])
        cnt = np.bincount(inv)
        for k, s, n in zip(keys.tolist(), sums.tolist(), cnt.tolist()):
            acc_ = self._scalars.setdefault(k, {}).setdefault(name, [0.0, 0])
            acc_[0] += s
            acc_[1] += n
        return self

    def merge(self, other: "Trends") -> "Trends":
        if (self.harmonics, self.by_revs, self.length) != (other.harmonics, other.by_revs, other.length):
            raise ValueError("trends: cannot merge trend accumulators with different intervals")
        for k, iv in other._iv.items():
            if k in self._iv:
                self._iv[k].merge(iv)
            else:
                self._iv[k] = iv
        for k, d in other._scalars.items():
            for name, (s, n) in d.items():
                acc_ = self._scalars.setdefault(k, {}).setdefault(name, [0.0, 0])
                acc_[0] += s
                acc_[1] += n
        return self

    def result(self) -> dict:
        """``rows`` (one dict per interval, in time order; schema of :func:`trend_row`) and
        ``short_intervals`` (how many got NaN amplitudes)."""
        rows, short = [], 0
        for k in sorted(self._iv):
            iv = self._iv[k]
            sc = {n: s / c for n, (s, c) in self._scalars.get(k, {}).items() if c}
            row = iv.row(sc)
            short += iv.amplitudes() is None
            rows.append(row)
        return {"rows": rows, "short_intervals": short}
