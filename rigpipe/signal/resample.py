"""Uniform time grids, the content-based sampling rate, interpolation of encoder
angle against edge time, anti-alias decimation, and angle-domain resampling.

Method
------
Edge angles are known at the (non-uniform) edge times. The angle between edges
is a monotone cubic (PCHIP, Fritsch & Carlson, SIAM J. Numer. Anal. 17, 1980) of
time, which keeps sub-line accuracy without overshoot. It is evaluated on a fine
uniform grid at least as dense as the edge rate, so the edge-time quantisation
noise (white up to f_e/2, encoder-noise note) is represented and not folded; then
a linear-phase FIR low-pass removes everything above the target Nyquist before
keeping every q-th sample (polyphase, :func:`scipy.signal.resample_poly`). The
linear trend (mean speed) is removed before filtering and added back after, so the
filter never sees a ramp.
"""
from __future__ import annotations

import math

import numpy as np
from scipy import interpolate, signal

from rigpipe.errors import InputError


def choose_rate(mesh_hz: float, harmonics: int, samples_per_period: int = 20,
                round_to_hz: float = 1000.0) -> float:
    """Grid rate from the content: ``samples_per_period`` samples per period of the
    highest analysed mesh harmonic, rounded up to ``round_to_hz``.

    ``f_s = ceil(s · N_h · f_m / r) · r`` with f_m = z_p·n_p/60 (seed 003,
    "Experimental Setup": mesh frequency of the pinion at speed n_p in rpm).
    """
    if mesh_hz <= 0 or harmonics < 1:
        raise InputError(f"choose_rate: mesh frequency {mesh_hz:.3g} Hz and harmonics {harmonics} must be > 0")
    fs = samples_per_period * harmonics * mesh_hz
    return float(math.ceil(fs / round_to_hz) * round_to_hz) if round_to_hz else float(fs)


def common_span(spans: dict[str, tuple[float, float]]) -> tuple[float, float]:
    """The time span every channel covers: (latest start, earliest end).

    Raises InputError naming the channels when they do not overlap.
    """
    if not spans:
        raise InputError("no channels to put on a common time grid")
    t0 = max(s[0] for s in spans.values())
    t1 = min(s[1] for s in spans.values())
    if not t1 > t0:
        desc = ", ".join(f"{k} {a:.6g}..{b:.6g} s" for k, (a, b) in spans.items())
        raise InputError(f"channels do not overlap in time ({desc})")
    return t0, t1


#: a step longer than this many typical steps is a gap (the store's clean-up counts gaps the same way)
GAP_FACTOR = 1.5


def typical_step(t: np.ndarray, nominal_rate_hz: float | None = None) -> float:
    """The channel's sample (or edge) spacing, s: 1/nominal rate, else the median step (of at
    most ~100k evenly spaced steps)."""
    if nominal_rate_hz:
        return 1.0 / float(nominal_rate_hz)
    d = np.diff(np.asarray(t, dtype=np.float64))
    return float(np.median(d[:: max(1, d.size // 100_000)])) if d.size else 0.0


def contiguous_runs(t: np.ndarray, max_step: float) -> np.ndarray:
    """Index ranges ``[start, stop)`` (a (k, 2) int array) of the runs of ``t`` between steps longer
    than ``max_step`` (the gaps: dropped blocks, missing edges)."""
    t = np.asarray(t, dtype=np.float64)
    brk = np.flatnonzero(np.diff(t) > max_step) + 1
    return np.stack([np.concatenate(([0], brk)), np.concatenate((brk, [t.size]))], axis=1).astype(np.int64)


def intersect_spans(span_lists: list[list[tuple[float, float]]]) -> list[tuple[float, float]]:
    """The time covered by every channel: the intersection of unions of sorted, disjoint
    closed intervals (one list per channel), as sorted disjoint intervals of positive length."""
    cur = list(span_lists[0]) if span_lists else []
    for other in span_lists[1:]:
        out, i, j = [], 0, 0
        while i < len(cur) and j < len(other):
            lo, hi = max(cur[i][0], other[j][0]), min(cur[i][1], other[j][1])
            if hi > lo:
                out.append((lo, hi))
            if cur[i][1] < other[j][1]:
                i += 1
            else:
                j += 1
        cur = out
    return cur


def uniform_grid(t0: float, t1: float, rate_hz: float) -> np.ndarray:
    """``t0 + k/rate`` for all k with the time ≤ t1."""
    n = int(math.floor((t1 - t0) * rate_hz + 1e-9)) + 1
    return t0 + np.arange(n, dtype=np.float64) / rate_hz


def seconds_since(time_ns: np.ndarray, origin_ns: int) -> np.ndarray:
    """Float seconds of int64 ns device times relative to an int64 origin.

    The origin is subtracted in integers before the conversion to float, so a time
    keeps its nanosecond resolution whatever the epoch of the device clock (a float64
    of an epoch time, ~1.7·10⁹ s, resolves only ~238 ns)."""
    return (np.asarray(time_ns, dtype=np.int64) - np.int64(origin_ns)).astype(np.float64) * 1e-9


def source_rate(t: np.ndarray, *, name: str = "channel") -> float:
    """Mean sample (or edge) rate of a time vector, Hz (InputError naming ``name`` when fewer
    than 2 samples or no time span)."""
    t = np.asarray(t)
    if t.size < 2 or not float(t[-1] - t[0]) > 0:
        raise InputError(f"{name}: {t.size} sample(s) spanning no time; need at least 2 to know its rate")
    return (t.size - 1) / float(t[-1] - t[0])


def to_grid(t: np.ndarray, x: np.ndarray, grid_t: np.ndarray, *, method: str = "pchip",
            name: str = "channel") -> np.ndarray:
    """Interpolate samples ``x(t)`` onto the uniform ``grid_t`` with anti-aliasing.

    Parameters
    ----------
    t, x : arrays
        Source times (s, increasing, any spacing) and values.
    grid_t : array
        Target uniform grid (s), inside ``[t[0], t[-1]]``.
    method : ``"pchip"`` (monotone cubic; for angle against edge time) or ``"cubic"``
        (not-a-knot cubic spline; for sampled physical signals).

    Notes
    -----
    When the source is denser than the grid (``q = ceil(f_src / f_grid) > 1``):

    - ``pchip`` (encoder edges): the grid value is the mean of the monotone cubic over
      the grid cell (:func:`_cell_average`), which averages every edge in the cell —
      the anti-alias filter matched to white edge-time quantisation noise — with its
      sinc droop compensated;
    - ``cubic`` (sampled channels): the signal is evaluated on a grid ``q`` times finer,
      low-passed by the linear-phase Kaiser FIR of :func:`scipy.signal.resample_poly`
      (cut-off at the target Nyquist, > 60 dB stopband) and decimated by ``q``.

    Either way anti-aliasing comes before decimation. The first
    and last ~10 grid samples carry the filter's start-up and are trimmed by the
    derive step.
    """
    t = np.asarray(t, dtype=np.float64)
    x = np.asarray(x, dtype=np.float64)
    g = np.asarray(grid_t, dtype=np.float64)
    if t.size < 4:
        raise InputError(f"{name}: {t.size} samples; need at least 4 to interpolate")
    if g[0] < t[0] - 1e-12 or g[-1] > t[-1] + 1e-12:
        raise InputError(f"{name}: grid {g[0]:.6g}..{g[-1]:.6g} s runs outside the data {t[0]:.6g}..{t[-1]:.6g} s")
    rate = (g.size - 1) / (g[-1] - g[0]) if g.size > 1 else 1.0
    q = max(1, int(math.ceil(source_rate(t) / rate - 1e-9)))
    slope = (x[-1] - x[0]) / (t[-1] - t[0])
    y = x - slope * (t - t[0])
    if method == "pchip":
        out = _pchip_blocks(t, x, y, slope, g, rate, q)
    elif method == "cubic":
        f = interpolate.CubicSpline(t, y, extrapolate=True)
        if q == 1:
            out = f(g)
        else:
            fine = g[0] + np.arange((g.size - 1) * q + 1, dtype=np.float64) / (rate * q)
            yf = f(np.minimum(fine, t[-1]))
            out = signal.resample_poly(yf, 1, q, window=("kaiser", 8.0))[: g.size]
    else:
        raise InputError(f"{name}: unknown interpolation method {method!r} (pchip, cubic)")
    return out + slope * (g - t[0])


def pchip_slopes(h: np.ndarray, m: np.ndarray) -> np.ndarray:
    """Knot slopes of the monotone piecewise cubic (Fritsch & Carlson 1980; the
    weighted harmonic mean of Fritsch & Butland, SIAM J. Sci. Stat. Comput. 5, 1984,
    as in ``scipy.interpolate.PchipInterpolator``): zero at local extrema, one-sided
    secant slopes at the ends. ``h`` are the knot spacings, ``m`` the secant slopes."""
    d = np.empty(m.size + 1)
    d[0], d[-1] = m[0], m[-1]
    m0, m1, h0, h1 = m[:-1], m[1:], h[:-1], h[1:]
    w1 = 2 * h1 + h0
    w2 = h1 + 2 * h0
    same = (m0 * m1) > 0
    with np.errstate(divide="ignore", invalid="ignore"):
        hm = (w1 + w2) / (w1 / m0 + w2 / m1)
    d[1:-1] = np.where(same, hm, 0.0)
    return d


def _locate(t: np.ndarray, xq: np.ndarray):
    k = np.clip(np.searchsorted(t, xq, side="right") - 1, 0, t.size - 2)
    h = t[k + 1] - t[k]
    return k, h, (xq - t[k]) / h


def hermite_eval(t: np.ndarray, y: np.ndarray, d: np.ndarray, xq: np.ndarray) -> np.ndarray:
    """Cubic Hermite interpolant with knot values ``y`` and slopes ``d`` at ``xq``."""
    k, h, s = _locate(t, xq)
    s2, s3 = s * s, s * s * s
    return (y[k] * (2 * s3 - 3 * s2 + 1) + h * d[k] * (s3 - 2 * s2 + s)
            + y[k + 1] * (-2 * s3 + 3 * s2) + h * d[k + 1] * (s3 - s2))


def hermite_integral(t: np.ndarray, y: np.ndarray, d: np.ndarray, xq: np.ndarray) -> np.ndarray:
    """∫ from t[0] to xq of the cubic Hermite interpolant (exact)."""
    h = np.diff(t)
    full = h * (0.5 * (y[:-1] + y[1:]) + h * (d[:-1] - d[1:]) / 12.0)
    C = np.concatenate(([0.0], np.cumsum(full)))
    k, hk, s = _locate(t, xq)
    s2, s3, s4 = s * s, s ** 3, s ** 4
    part = hk * (y[k] * (s - s3 + 0.5 * s4) + hk * d[k] * (0.5 * s2 - 2 * s3 / 3 + 0.25 * s4)
                 + y[k + 1] * (s3 - 0.5 * s4) + hk * d[k + 1] * (0.25 * s4 - s3 / 3))
    return C[k] + part


#: grid cells per block of the encoder path (keeps the per-edge temporaries in cache; linear cost)
BLOCK_CELLS = 1 << 14


def _pchip_blocks(t, x, y, slope, g, rate, q) -> np.ndarray:
    """PCHIP of ``x(t)`` (slopes from ``x``, values of the detrended ``y``) onto ``g``:
    point values (q = 1) or droop-compensated cell means (q > 1), block by block.

    Each block takes the edges covering its cells plus two knots either side, so the
    slopes (a 3-knot stencil) and the cell integrals equal those of the whole record."""
    dt = 1.0 / rate
    raw = np.empty(g.size)
    for a in range(0, g.size, BLOCK_CELLS):
        b = min(a + BLOCK_CELLS, g.size)
        lo = max(int(np.searchsorted(t, g[a] - dt, side="right")) - 3, 0)
        hi = min(int(np.searchsorted(t, g[b - 1] + dt, side="left")) + 3, t.size)
        tt, yy = t[lo:hi], y[lo:hi]
        h = np.diff(tt)
        d = pchip_slopes(h, np.diff(x[lo:hi]) / h) - slope     # monotone slopes of x, then of y
        if q == 1:
            raw[a:b] = hermite_eval(tt, yy, d, np.clip(g[a:b], t[0], t[-1]))
        else:
            raw[a:b] = _cell_mean(tt, yy, d, g[a:b], dt, t[0], t[-1])
    if q == 1:
        return raw
    out = raw.copy()
    out[1:-1] = raw[1:-1] * (1 + 1 / 12) - (raw[:-2] + raw[2:]) / 24
    return out


def _cell_mean(t, y, d, g, dt, lo, hi) -> np.ndarray:
    e = np.clip(np.concatenate((g - dt / 2, [g[-1] + dt / 2])), lo, hi)
    Fe = hermite_integral(t, y, d, e)
    w = np.diff(e)
    return np.where(w > 0, np.diff(Fe) / np.where(w > 0, w, 1.0), hermite_eval(t, y, d, np.clip(g, lo, hi)))


def _cell_average(t: np.ndarray, y: np.ndarray, d: np.ndarray, g: np.ndarray, dt: float) -> np.ndarray:
    """Mean of the interpolant over each grid cell [g − dt/2, g + dt/2], droop-compensated.

    The cell mean is the exact integral of the piecewise cubic (its antiderivative
    at the cell edges), so every edge inside a cell contributes. For the white
    edge-time quantisation noise this is as good as an ideal anti-alias filter: the
    aliases of the boxcar's sinc² sum to one (Poisson summation), so the in-band
    noise density is the same as after an ideal low-pass, and the variance falls as
    1/m with m edges per cell. The boxcar's passband droop sinc(f/f_s) is compensated by the
    3-tap filter [−1/24, 1 + 1/12, −1/24] (error < 5·10⁻⁵ at f/f_s = 0.05, i.e. 20
    samples per period).
    """
    m = _cell_mean(t, y, d, g, dt, t[0], t[-1])
    out = m.copy()
    out[1:-1] = m[1:-1] * (1 + 1 / 12) - (m[:-2] + m[2:]) / 24
    return out


def angle_positions(angle: np.ndarray, samples_per_rev: int, *, name: str = "signal") -> tuple[np.ndarray, np.ndarray]:
    """Uniform shaft angles over whole revolutions and their fractional sample positions.

    For a signal on a uniform grid with shaft angle ``angle`` (increasing), returns
    ``theta`` (rad, from the first whole revolution, ``samples_per_rev`` per revolution)
    and ``pos``, the fractional grid index at which the shaft reaches each angle
    (linear inverse of the angle; its curvature is the speed fluctuation, negligible
    over one grid step).
    """
    angle = np.asarray(angle, dtype=np.float64)
    if np.any(np.diff(angle) <= 0):
        raise InputError(f"{name}: shaft angle not increasing; cannot resample to the angle domain")
    two_pi = 2 * np.pi
    m0 = math.ceil(angle[0] / two_pi)
    a0 = m0 * two_pi
    revs = int(math.floor((angle[-1] - a0) / two_pi))
    if revs < 1:
        raise InputError(f"{name}: less than one whole revolution "
                         f"({(angle[-1] - angle[0]) / two_pi:.2f} rev) for angle-domain resampling")
    theta = revolution_angles(m0, revs, samples_per_rev)
    pos = np.interp(theta, angle, np.arange(angle.size, dtype=np.float64))
    return theta - a0, pos


def revolution_angles(first_rev: int, revs: int, samples_per_rev: int) -> np.ndarray:
    """The uniform shaft angles of revolutions ``first_rev .. first_rev + revs − 1``:
    ``2π·m + k·2π/samples_per_rev`` (rad, k = 0 .. samples_per_rev − 1), revolution by revolution.

    Each angle depends only on (m, k), never on where the record starts, so a block of a long
    record gives bit for bit the angles of the whole record (:mod:`rigpipe.signal.accumulate`)."""
    m = np.arange(first_rev, first_rev + revs, dtype=np.float64) * (2 * np.pi)
    k = np.arange(samples_per_rev, dtype=np.float64) * (2 * np.pi / samples_per_rev)
    return (m[:, None] + k[None, :]).ravel()


def sample_at(x: np.ndarray, pos: np.ndarray) -> np.ndarray:
    """4-point (cubic) Lagrange interpolation of a uniformly sampled ``x`` at fractional
    indices ``pos``. Amplitude error at 20 samples per period: < 2.5·10⁻⁴ (mid-sample
    response (9/8)cos(ωh/2) − (1/8)cos(3ωh/2))."""
    x = np.asarray(x, dtype=np.float64)
    i = np.clip(np.floor(pos).astype(np.int64), 1, x.size - 3)
    u = pos - i
    xm, x0, x1, x2 = x[i - 1], x[i], x[i + 1], x[i + 2]
    um, u1, u2 = u + 1.0, u - 1.0, u - 2.0
    return (-xm * u * u1 * u2 / 6.0 + x0 * um * u1 * u2 / 2.0
            - x1 * um * u * u2 / 2.0 + x2 * um * u * u1 / 6.0)


def angle_domain(t: np.ndarray, x: np.ndarray, angle: np.ndarray, samples_per_rev: int,
                 *, name: str = "signal") -> tuple[np.ndarray, np.ndarray]:
    """Resample ``x(t)`` (uniform ``t``) at uniform shaft angle, ``samples_per_rev`` per
    revolution, over whole revolutions (:func:`angle_positions`, :func:`sample_at`).

    Returns
    -------
    theta : array (rad, from the first whole revolution)
    x_theta : array
    """
    theta, pos = angle_positions(angle, samples_per_rev, name=name)
    return theta, sample_at(x, pos)
