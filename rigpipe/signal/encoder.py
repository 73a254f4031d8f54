"""Encoder angle from edge blocks or sampled position counts, and the
line-spacing (graduation) correction.

Conventions
-----------
An N-line encoder produces one counted edge per line. Edge ``j`` (its running
``edge_index``) sits at the nominal angle ``θ_j = 2π·j/N``; its time is the
counter value divided by the counter clock. Angles are in rad, times in s,
and both grow in the shaft's positive (drive) direction.

References
----------
- Time-interval measurement of angular motion, quantisation of edge times:
  docs/encoder-noise.md ("Quantization of edge times").
- Seed 003, "Experimental Setup and Validation":
  two encoders timed by a 40 MHz counter card.
- B. R. Resor, M. W. Trethewey, K. P. Maynard, "Compensation for encoder
  geometry and shaft speed variation in time interval torsional vibration
  measurement", J. Sound Vib. 286 (2005) 897-920: per-line spacing errors
  estimated by synchronous averaging over many revolutions.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Callable, Iterable

import numpy as np

from rigpipe.counters import unwrap_counter
from rigpipe.errors import InputError

TWO_PI = 2.0 * np.pi


# --------------------------------------------------------------------------- edges
def edge_times(tick: np.ndarray, counter_clock_hz: float, *, time_ns: np.ndarray | None = None,
               origin_ns: int | None = None, name: str = "encoder") -> np.ndarray:
    """Edge times in s from counter ticks, relative to an int64 origin.

    ``t_j = (tick_j − tick_0) / f_c`` (time-interval method, seed 003 "Experimental Setup").
    When the device timestamps ``time_ns`` of the same edges are given, the
    counter time base is shifted by the mean offset to them, so that edges and
    sampled channels share one clock while keeping the counter's resolution.

    Every absolute time stays int64 ns: the origin is subtracted from the device
    timestamps in integers *before* any float arithmetic. (A float64 of an epoch time,
    ~1.7·10⁹ s, resolves only 2⁻²² s ≈ 238 ns, ten 40 MHz ticks — issue 11 §1.)

    Parameters
    ----------
    tick : int array
        Unwrapped counter values of successive edges.
    counter_clock_hz : float
        Counter clock f_c (Hz).
    time_ns : int array, optional
        Device timestamps (ns) of the same edges.
    origin_ns : int, optional
        Origin (int ns on the device clock) of the returned times, e.g. the store's
        ``time_origin_ns``; default the first device timestamp ``time_ns[0]``
        (without ``time_ns``: the first edge).
    name : str
        Channel name used in error messages.

    Raises
    ------
    InputError
        Ticks that do not strictly increase (the first offending position is named).
    """
    tick = np.asarray(tick)
    if tick.size < 2:
        raise InputError(f"{name}: only {tick.size} edge(s); need at least 2")
    if not counter_clock_hz or counter_clock_hz <= 0:
        raise InputError(f"{name}: counter_clock_hz must be > 0 (got {counter_clock_hz})")
    if not bool(np.all(tick[1:] > tick[:-1])):
        bad = np.flatnonzero(np.diff(tick) <= 0)
        i = int(bad[0])
        raise InputError(f"{name}: edge ticks do not increase at edge {i + 1} "
                         f"(tick {int(tick[i])} then {int(tick[i + 1])}; {bad.size} such place(s))")
    t = (tick - tick[0]).astype(np.float64)
    t *= 1.0 / float(counter_clock_hz)
    if time_ns is not None:
        tn = np.asarray(time_ns, dtype=np.int64)
        first = int(tn[0])
        o = first if origin_ns is None else int(origin_ns)
        rel = (tn - tn[0]).astype(np.float64)                    # int64 difference, then float
        t += (float(rel.mean()) * 1e-9 - float(t.mean())) + (first - o) * 1e-9
    return t


def edge_angles(edge_index: np.ndarray, lines_per_rev: int, *, name: str = "encoder") -> np.ndarray:
    """Nominal angle of each edge, ``θ_j = 2π·j/N`` (rad).

    Missing edges (gaps in ``edge_index``) are allowed; a non-increasing index is not.
    """
    j = np.asarray(edge_index, dtype=np.int64)
    if lines_per_rev is None or lines_per_rev <= 0:
        raise InputError(f"{name}: lines_per_rev must be > 0 (got {lines_per_rev})")
    if not bool(np.all(j[1:] > j[:-1])):
        bad = np.flatnonzero(np.diff(j) <= 0)
        i = int(bad[0])
        raise InputError(f"{name}: edge_index does not increase at edge {i + 1} "
                         f"({int(j[i])} then {int(j[i + 1])})")
    return j.astype(np.float64) * (TWO_PI / lines_per_rev)


# --------------------------------------------------------------------------- sampled counts
def position_angle(count: np.ndarray, counts_per_rev: int, modulus: int | None = None) -> np.ndarray:
    """Shaft angle (rad) from sampled position counts, unwrapping rollover first.

    Parameters
    ----------
    count : int array
        Position counts as sampled (possibly wrapped); each step is taken the shortest
        way round the counter (:func:`rigpipe.counters.unwrap_counter`, ``signed=True``).
    counts_per_rev : int
        Counts per shaft revolution.
    modulus : int, optional
        Counter rollover (default ``counts_per_rev``, a single-turn absolute encoder).
    """
    u = unwrap_counter(np.asarray(count, dtype=np.int64), int(modulus or counts_per_rev), signed=True)
    return u.astype(np.float64) * (TWO_PI / counts_per_rev)


# --------------------------------------------------------------------------- encoder model
def simulate_edges(phi: Callable[[np.ndarray], np.ndarray], dphi: Callable[[np.ndarray], np.ndarray],
                   duration_s: float, lines_per_rev: int, counter_clock_hz: float, *,
                   line_error_rad: np.ndarray | None = None, t0_ticks: float = 0.0,
                   newton_iterations: int = 4) -> tuple[np.ndarray, np.ndarray]:
    """Edge ticks an ideal counter records for a known shaft motion φ(t).

    Edge ``j`` fires when φ(t) reaches ``2π j/N + e_{j mod N}`` (``e`` = line
    spacing error); the time is found by Newton iterations and floored to the
    counter tick (quantisation of the note's "Quantization of edge times").
    The motion must be monotone increasing over ``[0, duration_s]``.

    Returns
    -------
    tick : int64 array
    edge_index : int64 array
    """
    N = int(lines_per_rev)
    j_last = int(np.floor(phi(np.array([duration_s]))[0] / (TWO_PI / N)))
    j_first = int(np.ceil(phi(np.array([0.0]))[0] / (TWO_PI / N)))
    j = np.arange(j_first, j_last + 1, dtype=np.int64)
    target = j * (TWO_PI / N)
    if line_error_rad is not None:
        target = target + np.asarray(line_error_rad)[j % N]
    w0 = float(dphi(np.array([0.0]))[0])
    t = (target - phi(np.array([0.0]))[0]) / w0
    for _ in range(newton_iterations):
        t = t - (phi(t) - target) / dphi(t)
    keep = (t >= 0) & (t <= duration_s)
    tick = np.floor(t[keep] * counter_clock_hz + t0_ticks).astype(np.int64)
    return tick, j[keep]


# --------------------------------------------------------------------------- graduation correction
@dataclass
class GraduationEstimate:
    """Estimated line-spacing error of an encoder.

    Attributes
    ----------
    error_rad : (N,) array
        Angle error of each line ``k`` (the line sits at ``2πk/N + error_rad[k]``).
    excluded_orders : list of int
        Shaft orders left out of the correction (set to zero).
    revolutions : int
        Number of whole revolutions averaged.
    """

    error_rad: np.ndarray
    excluded_orders: list[int] = field(default_factory=list)
    revolutions: int = 0

    @property
    def rms_arcsec(self) -> float:
        return float(np.sqrt(np.mean(self.error_rad ** 2)) * 180 / np.pi * 3600)

    def summary(self) -> dict:
        e = self.error_rad * 180 / np.pi * 3600
        return {"lines": int(e.size), "revolutions": self.revolutions,
                "rms_arcsec": self.rms_arcsec, "peak_to_peak_arcsec": float(np.ptp(e)),
                "excluded_orders": _compress_orders(self.excluded_orders)}


def mesh_exclusion_orders(teeth: int, lines_per_rev: int, *, width: int = 0,
                          extra: Iterable[int] = (1,)) -> list[int]:
    """Shaft orders to keep out of the graduation correction.

    The mesh repeats ``teeth`` times per revolution of the shaft the encoder is
    on, so mesh content sits at shaft orders ``k·teeth`` and would be absorbed by
    a plain synchronous average (encoder-noise note, "What follows for rigpipe").
    Orders ``k·teeth ± width`` and the ``extra`` orders (default: order 1, where
    disc eccentricity and shaft runout cannot be told apart at one speed) are
    returned.
    """
    half = lines_per_rev // 2
    out = set(int(o) for o in extra if 0 < o <= half)
    for m in range(teeth, half + 1, teeth):
        for s in range(-width, width + 1):
            if 0 < m + s <= half:
                out.add(m + s)
    return sorted(out)


def estimate_graduation_error(edge_time: np.ndarray, edge_index: np.ndarray, lines_per_rev: int, *,
                              exclude_orders: Iterable[int] = (), name: str = "encoder") -> GraduationEstimate:
    """Per-line spacing error by synchronous averaging (Resor, Trethewey & Maynard 2005).

    With the shaft angle φ(t) = Ω t + ψ(t), edge j fires when φ = θ_j + e_j, so
    ``u_j = Ω_j (t_j − T_j) = e_j − (ψ_j − ⟨ψ⟩)`` where ``T_j`` is the
    one-revolution centred moving average of the edge times (exact for all
    integer orders ≥ 1, so the line pattern passes unchanged) and ``Ω_j`` the local
    mean speed over that revolution. Averaging ``u`` over revolutions line by line
    leaves ``e_k`` plus the shaft-synchronous part of the motion. The latter sits at
    the mesh orders and their multiples (and order 1 for runout), which are
    removed in the order domain (``exclude_orders``) — see the encoder-noise note.

    Parameters
    ----------
    edge_time : float array (s), edge_index : int array, lines_per_rev : int
    exclude_orders : iterable of int
        Orders (1..N/2) set to zero in the estimate; see :func:`mesh_exclusion_orders`.

    Raises
    ------
    InputError
        Fewer than 3 whole revolutions, or missing edges.
    """
    N = int(lines_per_rev)
    t = np.asarray(edge_time, dtype=np.float64)
    j = np.asarray(edge_index, dtype=np.int64)
    if not bool(np.all(j[1:] > j[:-1])):
        raise InputError(f"{name}: graduation correction needs an increasing edge_index")
    # contiguous runs of edges (a dropped block leaves a jump in the index): each run is averaged
    # on its own, with its lines identified by the index, and the runs add up line by line
    brk = np.flatnonzero(np.diff(j) != 1) + 1
    bounds = np.concatenate(([0], brk, [j.size]))
    acc = np.zeros(N)
    cnt = np.zeros(N)
    for a, b in zip(bounds[:-1], bounds[1:]):
        if b - a > N + 1:
            ra, rc = _line_sums(t[a:b], j[a:b], N)
            acc += ra
            cnt += rc
    missing = int(j[-1] - j[0]) + 1 - j.size
    return graduation_from_sums(acc, cnt, N, exclude_orders=exclude_orders, name=name, missing=missing)


def graduation_from_sums(acc: np.ndarray, cnt: np.ndarray, lines_per_rev: int, *, exclude_orders: Iterable[int] = (),
                         name: str = "encoder", missing: int = 0) -> GraduationEstimate:
    """The estimate of :func:`estimate_graduation_error` from its per-line sums and counts of
    ``u_j`` (:func:`_line_sums`, added up over the contiguous runs, e.g. block by block of a long
    record); ``missing``: edges missing in edge_index (for the message)."""
    N = int(lines_per_rev)
    if cnt.sum() < 3 * N:
        raise InputError(f"{name}: graduation correction needs at least 4 revolutions of contiguous edges "
                         f"({cnt.sum() / N + (1 if cnt.sum() else 0):.1f} usable"
                         f"{f'; {missing} edge(s) missing in edge_index' if missing else ''})")
    e = acc / np.maximum(cnt, 1)
    E = np.fft.rfft(e - e.mean())
    E[0] = 0.0
    ex = sorted(int(o) for o in exclude_orders if 0 < int(o) < E.size)
    E[ex] = 0.0
    err = np.fft.irfft(E, n=N)
    return GraduationEstimate(error_rad=err, excluded_orders=ex, revolutions=int(cnt.sum() // N))


def _line_sums(t: np.ndarray, j: np.ndarray, N: int) -> tuple[np.ndarray, np.ndarray]:
    """Per-line sums and counts of ``u_j`` over one contiguous run of edges (see
    :func:`estimate_graduation_error`).

    A changing speed (a run-up) is allowed for in two steps, both blind to the line pattern:

    - the one-revolution average ``T_j`` of the edge times lags the edge time by the curvature
      of t(j): for t = t_j + b·i + c·i² the trapezoid average over i = −h..h (N = 2h) is
      t_j + c·(N²/12 + 1/6). The curvature comes from the same line one revolution either side,
      ``D2_j = t_{j+N} − 2 t_j + t_{j−N} = 2 c N²`` (the line error cancels), so ``T_j`` is
      corrected by ``D2_j·(1/24 + 1/(12 N²))``;
    - what drifts slowly beyond that is removed as the mean of ``u`` over each whole revolution
      (where the line pattern sums to zero), interpolated linearly between revolution centres.

    Without them a 400 -> 1300 rpm ramp in 2 s gave 201 arcsec peak to peak of line "error" on an
    encoder without any (0.12 arcsec at a steady speed); the first edges and the last of a run,
    one revolution and a half at each end, are not used."""
    # one-revolution centred trapezoid average (N+1 taps, half weight at the ends) in blocks of
    # revolutions (local cumulative sums: cache-sized temporaries, linear cost, and no precision
    # loss from one long cumulative sum)
    h = N // 2
    n = t.size
    first, last = h, n - N - h              # window starts s: window s..s+N, centre s+h, D2 needs s-h .. s+N+h
    M = last - first
    if M < N:
        return np.zeros(N), np.zeros(N)
    t0 = t[0]
    u_all = np.empty(M)
    k2 = 1.0 / 24.0 + 1.0 / (12.0 * N * N)
    B = 8 * N                     # a multiple of N: every block starts at the same line
    for b0 in range(0, M, B):
        b1 = min(b0 + B, M)
        L = b1 - b0
        s0 = first + b0
        tt = t[s0 - h:s0 + L + N + h] - t0          # local index 0 is edge s0 - h
        c = np.empty(tt.size + 1)
        c[0] = 0.0
        np.cumsum(tt, out=c[1:])
        lo, hi = tt[h:h + L], tt[h + N:h + N + L]
        T = ((c[h + N + 1:h + N + 1 + L] - c[h:h + L]) - 0.5 * (lo + hi)) / N
        ctr = tt[2 * h:2 * h + L]
        d2 = tt[N + 2 * h:N + 2 * h + L] - 2.0 * ctr + tt[:L]
        u_all[b0:b1] = (TWO_PI / (hi - lo)) * (ctr - (T - k2 * d2))
    R = M // N
    if R >= 2:                    # the slow drift: per-revolution means, linear between their centres
        means = u_all[:R * N].reshape(R, N).mean(axis=1)
        u_all -= np.interp(np.arange(M, dtype=np.float64), np.arange(R) * N + 0.5 * (N - 1), means)
    start = int(j[first + h] % N)
    Rb = (start + M + N - 1) // N
    buf = np.zeros(Rb * N)
    buf[start:start + M] = u_all
    acc = buf.reshape(Rb, N).sum(axis=0)
    cnt = np.full(N, M // N, dtype=np.float64)        # centres first+h .. are lines start, start+1, ...
    extra = M % N
    cnt[(start + np.arange(extra)) % N] += 1
    return acc, cnt


def corrected_angles(edge_index: np.ndarray, lines_per_rev: int, error_rad: np.ndarray) -> np.ndarray:
    """Edge angles with the line-spacing error applied: ``θ_j + e_{j mod N}``."""
    j = np.asarray(edge_index, dtype=np.int64)
    N = int(lines_per_rev)
    err = np.asarray(error_rad, dtype=np.float64)
    ang = edge_angles(j, N)
    if j.size and int(j[-1] - j[0]) == j.size - 1:       # contiguous (increasing is checked): tile the pattern
        k0 = int(j[0] % N)
        ang += np.tile(err, (k0 + j.size + N - 1) // N)[k0:k0 + j.size]
    else:
        ang += err[j % N]
    return ang


def _compress_orders(orders: list[int]) -> str:
    """'1, 47, 94, ...' shortened for reports."""
    if len(orders) <= 8:
        return ", ".join(str(o) for o in orders)
    return ", ".join(str(o) for o in orders[:6]) + f", ... ({len(orders)} orders)"
