"""Order tracking of a run-up or run-down: analysis windows over shaft revolutions, order
amplitudes and order spectra per window, order cuts against speed, resonances located on them.

Pure functions of arrays (scipy.signal style); nothing here reads a store.

Method
------
- **Windows** (:func:`plan_windows`) hold ``revolutions`` whole revolutions of the reference
  shaft, between its absolute revolution marks (θ = 2πk), stepping by ``revolutions·(1 − overlap)``;
  none spans a gap (one list of index ranges per contiguous segment). Each window is analysed on
  its own (:func:`window_row`), so windows can be computed block by block and assembled after
  (:func:`assemble`).
- **Angle domain.** In each window the signals are resampled at uniform shaft angle
  (:func:`rigpipe.signal.resample.angle_positions`, cubic Lagrange :func:`~rigpipe.signal.resample.sample_at`)
  with at least as many samples per revolution as the time grid has at the window's speed
  (never decimated in angle, so nothing above the chain's cut-off folds).
- **Order amplitude.** A Hann-windowed single-frequency DFT at the exact order ``o`` (cycles per
  revolution of the reference shaft): ``A(o) = 2 |Σ w_n x_n e^{−2πi o n / N_r}| / Σ w_n``. At the
  tone's own order the window's response is its maximum, so the peak amplitude of a stationary
  tone is exact whether or not ``o·R`` is an integer (no scalloping); leakage from a neighbour
  ``Δo`` away is below −31 dB for ``Δo ≥ 2/R`` (Hann main lobe ±2 bins of 1/R orders; F. J. Harris,
  "On the use of windows for harmonic analysis with the discrete Fourier transform", Proc. IEEE 66,
  1978, Table 1). The **order resolution** is 1/R orders (bin spacing), the Hann equivalent noise
  bandwidth 1.5/R.
- **Order spectrum** of each window (Hann, amplitude-scaled, bins of 1/R orders up to
  ``max_order``) for the waterfall / Campbell diagram (order or frequency = order × shaft
  frequency against speed).
- **Order cuts**: the amplitude of one order against the windows' mean speed.
- **Resonances** (:func:`resonances`): local maxima of an order cut (sorted by speed).
  *Amplification* = peak amplitude / off-resonance baseline, where the baseline is the higher of
  the two minima that bound the peak (the bases of its topographic prominence,
  :func:`scipy.signal.peak_prominences`): ``A_peak / (A_peak − prominence)``. The **−3 dB
  (half-power) width** is where the cut falls to ``A_peak/√2`` on each side (linear interpolation
  between windows); as frequencies ``f = o·n/60``, the damping ratio is the half-power bandwidth
  estimate ``ζ ≈ (f₂ − f₁) / (2 f_n)`` (D. J. Ewins, *Modal Testing: Theory, Practice and
  Application*, 2nd ed., Research Studies Press, 2000, §4.3.2 eq. (4.7); valid for light damping,
  a well separated mode and an excitation that changes little across the band).
- **Sweep rate.** Two limits, each reported with its numbers (:func:`sweep_rate_notes`):
  (1) within one window the speed changes by Δn, so the frequency of order ``o`` moves by
  ``o·Δn/60`` while the window resolves ``f_shaft/R``; (2) a resonance of bandwidth ``2ζf_n`` is
  swept through in ``T_hp = 2ζ f_n / ṙ`` (ṙ = o·dn/dt/60, Hz/s), which must be long against the
  mode's build-up time ``τ = 1/(2π ζ f_n)``: the ratio ``T_hp/τ = 4π ζ² f_n² / ṙ`` is reported; below
  :data:`MIN_DWELL_RATIO` the peak is lowered and moved in the sweep direction, and the width is
  that of the sweep, not of the mode. A resonance whose −3 dB band holds fewer than
  :data:`MIN_WINDOWS_IN_BAND` window steps has its width set by the windows (ζ an upper bound).
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Iterable, Sequence

import numpy as np

from rigpipe.errors import InputError
from rigpipe.signal import resample

TWO_PI = 2.0 * math.pi
#: T_hp / τ below this: the sweep is too fast for the resonance (peak lowered and shifted)
MIN_DWELL_RATIO = 10.0
#: fewer window steps than this across a −3 dB band: the width is set by the windows
MIN_WINDOWS_IN_BAND = 3
#: smallest peak / baseline reported as a resonance (a peak under 3 dB has no half-power width)
MIN_AMPLIFICATION = math.sqrt(2.0)
#: order bins either side of an order whose median amplitude is its noise level
NOISE_BINS = (3, 12)
#: smallest peak / noise level (in its window) reported as a resonance: 20 dB (the largest of
#: 25 windows of Rayleigh noise exceeds 4x its median with probability ~4e-4; 10x: never in practice)
MIN_SNR = 10.0


@dataclass
class OrderSet:
    """The orders tracked: label -> order (cycles per revolution of the reference shaft)."""

    orders: dict[str, float]
    reference: str = "pinion"

    @classmethod
    def for_pair(cls, teeth: tuple[int, int], *, reference: str = "pinion", mesh_orders: int = 3,
                 shaft_orders: int = 2) -> "OrderSet":
        """Mesh orders k·z_ref (k = 1..mesh_orders) and the shaft orders 1..shaft_orders of both
        wheels, in orders of the reference shaft (the other wheel's order s is s·z_ref/z_other)."""
        zp, zg = int(teeth[0]), int(teeth[1])
        zr, zo = (zp, zg) if reference == "pinion" else (zg, zp)
        other = "gear" if reference == "pinion" else "pinion"
        o = {f"mesh{k}": float(k * zr) for k in range(1, mesh_orders + 1)}
        for s in range(1, shaft_orders + 1):
            o[f"{reference}{s}"] = float(s)
            o[f"{other}{s}"] = float(s * zr / zo)
        return cls(o, reference)


# --------------------------------------------------------------------------- windows
def plan_windows(angle: np.ndarray, *, revolutions: int = 8, overlap: float = 0.5,
                 segments: Sequence[tuple[int, int]] | None = None, name: str = "shaft angle") -> list[tuple[int, int, float]]:
    """Analysis windows of ``revolutions`` whole revolutions of an increasing shaft angle.

    Returns ``(start, stop, theta0)`` per window: the index range ``[start, stop)`` of the grid
    samples it needs (two samples of margin either side for the cubic interpolation) and the
    revolution mark θ₀ (rad, a multiple of 2π) it starts at. Windows step by
    ``max(1, round(revolutions·(1 − overlap)))`` revolutions and stay inside one segment.
    """
    if revolutions < 1:
        raise InputError(f"revolutions: {revolutions} must be ≥ 1")
    if not 0.0 <= overlap < 1.0:
        raise InputError(f"overlap: {overlap} must be in [0, 1)")
    a = np.asarray(angle, dtype=np.float64)
    segs = [(0, a.size)] if not segments else [(int(s), int(e)) for s, e in segments]
    step = max(1, int(round(revolutions * (1.0 - overlap))))
    out: list[tuple[int, int, float]] = []
    for s, e in segs:
        seg = a[s:e]
        if seg.size < 8:
            continue
        if np.any(np.diff(seg) <= 0):
            raise InputError(f"{name}: not increasing; order tracking needs a turning shaft")
        k0 = math.ceil(seg[2] / TWO_PI)
        k_last = math.floor(seg[-3] / TWO_PI)
        for k in range(k0, k_last - revolutions + 1, step):
            th0, th1 = k * TWO_PI, (k + revolutions) * TWO_PI
            i0 = int(np.searchsorted(seg, th0, side="right")) - 3
            i1 = int(np.searchsorted(seg, th1, side="left")) + 3
            out.append((s + max(i0, 0), s + min(i1, seg.size), float(th0)))
    return out


# --------------------------------------------------------------------------- one window
def _hann(n: int) -> np.ndarray:
    return 0.5 - 0.5 * np.cos(TWO_PI * np.arange(n) / n)     # periodic Hann (DFT-even)


def window_row(time_s: np.ndarray, angle: np.ndarray, signals: dict[str, np.ndarray], orders: OrderSet, *,
               theta0: float, revolutions: int, rate_hz: float, max_order: float | None = None,
               spectrum: bool = True) -> dict:
    """Analyse one window (the arrays of :func:`plan_windows`'s index range).

    Returns a dict: ``time_s`` (centre), ``t_start_s``, ``t_end_s``, ``speed_rpm`` (mean of the
    reference shaft: R revolutions over their duration), ``speed_start_rpm`` / ``speed_end_rpm``
    (of the first and last revolution), ``revolutions``, ``order_resolution`` (1/R),
    ``samples_per_rev``, ``amplitudes`` {signal: {label: amplitude}} and, with ``spectrum``,
    ``spectra`` {signal: amplitude per order bin k/R, k = 0..⌊max_order·R⌋}.
    """
    t = np.asarray(time_s, dtype=np.float64)
    a = np.asarray(angle, dtype=np.float64)
    th1 = theta0 + revolutions * TWO_PI
    if a[0] > theta0 or a[-1] < th1:
        raise InputError(f"window at θ₀ = {theta0:.3f} rad: the angle {a[0]:.3f}..{a[-1]:.3f} rad does not "
                         f"cover {revolutions} revolution(s)")
    marks = theta0 + TWO_PI * np.arange(revolutions + 1)
    idx = np.arange(a.size, dtype=np.float64)
    t_marks = np.interp(np.interp(marks, a, idx), idx, t)
    dur = float(t_marks[-1] - t_marks[0])
    speed_hz = revolutions / dur
    # at least as fine in angle as the time grid at the window's highest speed (no decimation)
    rev_t = np.diff(t_marks)
    spr = int(2 * math.ceil(rate_hz * float(rev_t.min()) / 2.0))
    spr = max(spr, 16)
    n = revolutions * spr
    theta = theta0 + np.arange(n, dtype=np.float64) * (TWO_PI / spr)
    pos = np.interp(theta, a, idx)
    w = _hann(n)
    sw = float(w.sum())
    row = {"time_s": float(0.5 * (t_marks[0] + t_marks[-1])), "t_start_s": float(t_marks[0]),
           "t_end_s": float(t_marks[-1]), "speed_rpm": 60.0 * speed_hz,
           "speed_start_rpm": 60.0 / float(rev_t[0]), "speed_end_rpm": 60.0 / float(rev_t[-1]),
           "revolutions": int(revolutions), "order_resolution": 1.0 / revolutions, "samples_per_rev": spr,
           "amplitudes": {}, "noise": {}, "spectra": {}}
    tracked = np.array([o * revolutions for o in orders.orders.values()])
    phase_n = np.arange(n, dtype=np.float64) / spr          # revolutions from θ₀
    for name, x in signals.items():
        xt = resample.sample_at(np.asarray(x, dtype=np.float64), pos)
        xt = xt - xt.mean()
        xw = xt * w
        amps, noise = {}, {}
        X = 2.0 * np.abs(np.fft.rfft(xw)) / sw
        for label, o in orders.orders.items():
            if o >= spr / 2:
                amps[label] = noise[label] = float("nan")
                continue
            c = np.dot(xw, np.exp(-1j * TWO_PI * o * phase_n))
            amps[label] = float(2.0 * abs(c) / sw)
            noise[label] = _noise_near(X, o * revolutions, tracked)
        row["amplitudes"][name] = amps
        row["noise"][name] = noise
        if spectrum:
            kmax = X.size - 1 if max_order is None else min(X.size - 1, int(math.floor(max_order * revolutions)))
            row["spectra"][name] = X[: kmax + 1].astype(np.float32)
    return row


def _noise_near(X: np.ndarray, k0: float, tracked: np.ndarray) -> float:
    """Median amplitude of the order bins NOISE_BINS[0]..NOISE_BINS[1] away from bin ``k0`` on
    either side, leaving out bins within 2 of a tracked order (their Hann main lobes): the
    noise level an order amplitude is judged against."""
    lo, hi = NOISE_BINS
    k = np.concatenate((np.arange(math.floor(k0) - hi, math.floor(k0) - lo + 1),
                        np.arange(math.ceil(k0) + lo, math.ceil(k0) + hi + 1)))
    k = k[(k >= 1) & (k < X.size)]
    if tracked.size:
        k = k[np.min(np.abs(k[:, None] - tracked[None, :]), axis=1) > 2.0]
    return float(np.median(X[k])) if k.size else float("nan")


# --------------------------------------------------------------------------- all windows
@dataclass
class OrderTracking:
    """All windows of a record: per-window speeds, order cuts and order spectra.

    ``cuts`` is a long pandas DataFrame (one row per window × signal × order):
    ``window, time_s, t_start_s, t_end_s, speed_rpm, speed_change_rpm, signal, order_label, order,
    frequency_hz, amplitude, noise`` (noise: the median amplitude of the order bins 3–12 bins
    either side, tracked orders left out). ``spectra[signal]`` is a (windows × bins) array over orders
    ``k·order_resolution``.
    """

    cuts: object
    windows: object
    spectra: dict[str, np.ndarray] = field(default_factory=dict)
    orders: OrderSet | None = None
    revolutions: int = 8
    overlap: float = 0.5

    @property
    def order_resolution(self) -> float:
        return 1.0 / self.revolutions

    def cut(self, signal: str, label: str, *, noise: bool = False):
        """(speeds rpm, amplitudes, order) of one order cut, sorted by speed (with ``noise``, the
        noise levels as a 4th element)."""
        c = self.cuts
        g = c[(c["signal"] == signal) & (c["order_label"] == label)].sort_values("speed_rpm")
        out = (g["speed_rpm"].to_numpy(), g["amplitude"].to_numpy(), float(self.orders.orders[label]))
        return out + (g["noise"].to_numpy(),) if noise else out


def assemble(rows: Iterable[dict], orders: OrderSet, *, revolutions: int, overlap: float) -> OrderTracking:
    """Put the rows of :func:`window_row` (in any order; sorted by time here) into an
    :class:`OrderTracking`."""
    import pandas as pd

    rows = sorted(rows, key=lambda r: r["t_start_s"])
    if not rows:
        raise InputError("order tracking: no analysis window (the record holds fewer revolutions than one window)")
    wcols = ("time_s", "t_start_s", "t_end_s", "speed_rpm", "speed_start_rpm", "speed_end_rpm", "samples_per_rev")
    windows = pd.DataFrame({k: [r[k] for r in rows] for k in wcols})
    windows.insert(0, "window", np.arange(len(rows)))
    windows["speed_change_rpm"] = windows["speed_end_rpm"] - windows["speed_start_rpm"]
    names = list(rows[0]["amplitudes"])
    labels = list(orders.orders)
    nw, ns, no = len(rows), len(names), len(labels)
    amp = np.array([[[r["amplitudes"][s][lb] for lb in labels] for s in names] for r in rows], dtype=np.float64)
    noi = np.array([[[r["noise"][s][lb] for lb in labels] for s in names] for r in rows], dtype=np.float64)
    rep = lambda col: np.repeat(windows[col].to_numpy(), ns * no)  # noqa: E731
    ordv = np.array([orders.orders[lb] for lb in labels])
    cuts = pd.DataFrame({
        "window": rep("window"), "time_s": rep("time_s"), "t_start_s": rep("t_start_s"), "t_end_s": rep("t_end_s"),
        "speed_rpm": rep("speed_rpm"), "speed_change_rpm": rep("speed_change_rpm"),
        "signal": pd.Categorical(np.tile(np.repeat(np.array(names, dtype=object), no), nw), categories=names),
        "order_label": pd.Categorical(np.tile(np.array(labels, dtype=object), nw * ns), categories=labels),
        "order": np.tile(ordv, nw * ns)})
    cuts["frequency_hz"] = cuts["order"] * cuts["speed_rpm"] / 60.0
    cuts["amplitude"] = amp.reshape(-1)
    cuts["noise"] = noi.reshape(-1)
    spectra = {}
    for s in names:
        if rows[0]["spectra"].get(s) is not None:
            k = min(r["spectra"][s].size for r in rows)
            spectra[s] = np.stack([r["spectra"][s][:k] for r in rows])
    return OrderTracking(cuts, windows, spectra, orders, revolutions, overlap)


def track(time_s: np.ndarray, angle: np.ndarray, signals: dict[str, np.ndarray], orders: OrderSet, *,
          rate_hz: float, revolutions: int = 8, overlap: float = 0.5, max_order: float | None = None,
          segments: Sequence[tuple[int, int]] | None = None, spectrum: bool = True) -> OrderTracking:
    """Plan the windows, analyse each (:func:`window_row`) and assemble them (:func:`assemble`).

    ``angle`` is the reference shaft's angle (rad, increasing) on the uniform grid ``time_s``
    (``rate_hz``); ``signals`` are on the same grid; ``segments`` the contiguous index ranges."""
    t = np.asarray(time_s, dtype=np.float64)
    a = np.asarray(angle, dtype=np.float64)
    for k, v in signals.items():
        if np.asarray(v).shape != t.shape:
            raise InputError(f"{k}: {np.asarray(v).shape} samples, time_s has {t.shape}")
    if a.shape != t.shape:
        raise InputError(f"shaft angle: {a.shape} samples, time_s has {t.shape}")
    plan = plan_windows(a, revolutions=revolutions, overlap=overlap, segments=segments)
    if not plan:
        total = float((a[-1] - a[0]) / TWO_PI) if a.size else 0.0
        raise InputError(f"order tracking: {total:.1f} revolution(s) of the reference shaft; one analysis window "
                         f"needs {revolutions} whole revolutions (set fewer revolutions per window)")
    rows = [window_row(t[i0:i1], a[i0:i1], {k: np.asarray(v)[i0:i1] for k, v in signals.items()}, orders,
                       theta0=th0, revolutions=revolutions, rate_hz=rate_hz, max_order=max_order, spectrum=spectrum)
            for i0, i1, th0 in plan]
    return assemble(rows, orders, revolutions=revolutions, overlap=overlap)


# --------------------------------------------------------------------------- resonances
def _crossing(x0: float, y0: float, x1: float, y1: float, level: float) -> float:
    return x0 + (level - y0) * (x1 - x0) / (y1 - y0) if y1 != y0 else 0.5 * (x0 + x1)


def resonances(speed_rpm: np.ndarray, amplitude: np.ndarray, order: float, *, min_amplification: float = MIN_AMPLIFICATION,
               max_peaks: int = 3, sweep_rate_rpm_s: float | None = None, noise: np.ndarray | None = None,
               min_snr: float = MIN_SNR) -> list[dict]:
    """Resonance peaks of one order cut (sorted by speed; NaN windows are ignored).

    Each peak: ``speed_rpm`` (vertex of the parabola through the peak window and its two
    neighbours, kept inside them), ``frequency_hz`` (order × speed/60), ``amplitude`` (the
    peak window's), ``baseline`` and ``amplification`` (module doc), ``speed_lo_rpm`` /
    ``speed_hi_rpm`` and ``width_hz`` of the −3 dB band, ``damping_ratio`` (half-power,
    Ewins 2000 eq. (4.7)), ``windows_in_band`` and, given the sweep rate, ``dwell_ratio``
    (T_hp/τ = 4π ζ² f_n² / ṙ) with ``notes`` where the estimate is limited. Given the windows'
    ``noise`` levels, a peak less than ``min_snr`` × its window's noise is not a resonance
    (``snr_db`` reported). Largest first, at most ``max_peaks``.
    """
    from scipy.signal import find_peaks, peak_prominences

    s = np.asarray(speed_rpm, dtype=np.float64)
    y = np.asarray(amplitude, dtype=np.float64)
    nz = np.full(s.shape, np.nan) if noise is None else np.asarray(noise, dtype=np.float64)
    ok = np.isfinite(s) & np.isfinite(y)
    s, y, nz = s[ok], y[ok], nz[ok]
    srt = np.argsort(s, kind="stable")
    s, y, nz = s[srt], y[srt], nz[srt]
    if y.size < 3:
        return []
    idx, _ = find_peaks(y)
    if idx.size == 0:
        return []
    prom, lb, rb = peak_prominences(y, idx)
    out = []
    step_rpm = float(np.median(np.diff(s))) if s.size > 1 else float("nan")
    for i, p, l_, r_ in zip(idx, prom, lb, rb):
        peak = float(y[i])
        base = peak - float(p)
        amp_ratio = peak / base if base > 0 else float("inf")
        if amp_ratio < min_amplification:
            continue
        snr = peak / nz[i] if np.isfinite(nz[i]) and nz[i] > 0 else float("inf")
        if snr < min_snr:
            continue
        # parabolic vertex through (i-1, i, i+1)
        x0, x1, x2 = s[i - 1], s[i], s[i + 1]
        y0, y1, y2 = y[i - 1], y[i], y[i + 1]
        den = (x0 - x1) * (x0 - x2) * (x1 - x2)
        A = (x2 * (y1 - y0) + x1 * (y0 - y2) + x0 * (y2 - y1)) / den if den else 0.0
        B = (x2 * x2 * (y0 - y1) + x1 * x1 * (y2 - y0) + x0 * x0 * (y1 - y2)) / den if den else 0.0
        sv = float(np.clip(-B / (2 * A), x0, x2)) if A < 0 else float(x1)
        half = peak / math.sqrt(2.0)
        lo = hi = None
        j = i
        while j > l_ and y[j - 1] >= half:
            j -= 1
        if j > 0 and y[j - 1] < half and j - 1 >= l_:
            lo = _crossing(s[j - 1], y[j - 1], s[j], y[j], half)
        k = i
        while k < r_ and k + 1 < y.size and y[k + 1] >= half:
            k += 1
        if k + 1 < y.size and y[k + 1] < half and k + 1 <= r_:
            hi = _crossing(s[k], y[k], s[k + 1], y[k + 1], half)
        fn = order * sv / 60.0
        r = {"speed_rpm": sv, "frequency_hz": fn, "amplitude": peak, "baseline": base, "amplification": amp_ratio,
             "speed_lo_rpm": lo, "speed_hi_rpm": hi, "width_hz": None, "damping_ratio": None,
             "windows_in_band": None, "dwell_ratio": None,
             "snr_db": 20 * math.log10(snr) if math.isfinite(snr) else None, "notes": []}
        if lo is not None and hi is not None:
            width = order * (hi - lo) / 60.0
            r["width_hz"] = width
            r["damping_ratio"] = width / (2.0 * fn) if fn > 0 else None
            r["windows_in_band"] = (hi - lo) / step_rpm if step_rpm > 0 else None
            if r["windows_in_band"] is not None and r["windows_in_band"] < MIN_WINDOWS_IN_BAND:
                r["notes"].append(f"−3 dB band {hi - lo:.1f} rpm holds {r['windows_in_band']:.1f} window steps "
                                  f"({step_rpm:.1f} rpm each): the width is set by the windows, ζ is an upper bound")
        else:
            r["notes"].append("the cut does not fall to −3 dB on both sides of the peak (another peak, or the "
                              "end of the speed range): no half-power width or damping estimate")
        if sweep_rate_rpm_s and r["damping_ratio"]:
            rate_hz_s = abs(order * sweep_rate_rpm_s / 60.0)
            z = r["damping_ratio"]
            r["dwell_ratio"] = 4.0 * math.pi * z * z * fn * fn / rate_hz_s if rate_hz_s > 0 else None
            if r["dwell_ratio"] is not None and r["dwell_ratio"] < MIN_DWELL_RATIO:
                r["notes"].append(f"sweep too fast for this resonance: {rate_hz_s:.3g} Hz/s through a {r['width_hz']:.3g} Hz "
                                  f"band, {r['dwell_ratio']:.2g} build-up times in it (< {MIN_DWELL_RATIO:g}): the peak is "
                                  f"lowered and moved in the sweep direction, the width is the sweep's")
        out.append(r)
    out.sort(key=lambda d: -d["amplitude"])
    return out[:max_peaks]


def sweep_summary(windows, orders: OrderSet, revolutions: int) -> dict:
    """The sweep's numbers and, when it is too fast for the windows, a note with them.

    ``order_resolution`` (1/R), the median and largest |speed change per window| (rpm), the
    sweep rate (least-squares slope of the windows' speeds against time, rpm/s) and its
    direction, and ``smear_bins``: the largest frequency change of the highest tracked order
    within one window, in units of the window's frequency resolution f_shaft/R, evaluated at
    the slowest window (``o_max·|Δn|_max / n_min · R``). Above 1, a fixed-frequency resonance is
    smeared over more than one resolution bin within a window (``notes`` says so)."""
    sp = np.asarray(windows["speed_rpm"], dtype=np.float64)
    dn = np.abs(np.asarray(windows["speed_change_rpm"], dtype=np.float64))
    t = np.asarray(windows["time_s"], dtype=np.float64)
    rate = float(np.polyfit(t, sp, 1)[0]) if sp.size > 1 and t[-1] > t[0] else 0.0
    omax = max(orders.orders.values())
    nmin = max(float(sp.min()), 1e-9)
    bins = omax * float(dn.max()) / nmin * revolutions
    res = {"windows": int(sp.size), "revolutions_per_window": int(revolutions),
           "order_resolution": 1.0 / revolutions, "speed_min_rpm": float(sp.min()), "speed_max_rpm": float(sp.max()),
           "speed_change_per_window_rpm": {"median": float(np.median(dn)), "max": float(dn.max())},
           "speed_step_rpm": float(np.median(np.abs(np.diff(np.sort(sp))))) if sp.size > 1 else None,
           "sweep_rate_rpm_s": rate, "direction": "up" if rate > 0 else "down" if rate < 0 else "steady",
           "highest_order": float(omax), "smear_bins": bins, "notes": []}
    if bins > 1.0:
        res["notes"].append(
            f"sweep too fast for the resolution: the speed changes up to {dn.max():.1f} rpm within one "
            f"{revolutions}-revolution window (order resolution {1.0 / revolutions:.3g}; slowest window "
            f"{nmin:.0f} rpm), so order {omax:g} moves by {bins:.1f} frequency bins within a window; use "
            f"fewer revolutions per window or a slower sweep")
    return res
