"""Metrics, spectra and trends of derived signals that arrive in chunks (blocks of a long record).

Every whole-record quantity of :func:`rigpipe.derive.apply_chain` is computed here from
accumulators fed chunk by chunk, in time order, so memory does not grow with the record:

- summary moments (mean, RMS of the fluctuation, kurtosis, crest factor, peak-to-peak) and the
  speed-binned RMS: :class:`rigpipe.signal.accumulate.Moments` / ``SpeedBinnedRMS`` (pairwise update
  of central moments: Chan, Golub & LeVeque 1979; Pébay, Sandia SAND2008-6212, 2008);
- Welch averages (amplitude spectrum, PSD, order spectrum): the windows of each contiguous
  segment at the same positions as over the whole segment (a carry buffer holds the samples of
  the windows not yet complete), summed, divided by their number at the end — Welch's average
  over all windows of all segments (P. D. Welch, IEEE Trans. Audio Electroacoust. 15, 1967, eq. (3));
- the angle-domain resampling for the TSA and order spectra (uniform angle over the whole
  revolutions of each segment, 4-point Lagrange at the fractional positions: a carry of three
  samples), the TSA as the per-phase sum over revolutions (McFadden 1987);
- the one-revolution moving average of the speed for the stationarity test (a carry of one
  revolution), speed-binned RMS (bin edges from the speed range known beforehand);
- **trends**: one row per interval of ``interval_s`` seconds (speeds, per-signal RMS of the
  fluctuation about the interval mean and mesh-harmonic amplitudes by projection on the
  measured mesh phase with a Hann weight).

Chunks never span a segment boundary; a chunk says when it ends its segment.
"""
from __future__ import annotations

import math
from typing import Any

import numpy as np
from scipy import signal

from rigpipe.errors import InputError
from rigpipe.signal import noise, spectra
from rigpipe.signal.accumulate import Moments, SpeedBinnedRMS, speed_bin_edges   # the shared accumulators


# --------------------------------------------------------------------------- Welch
class Welch:
    """Welch's average over the windows of contiguous segments fed in chunks (module docstring):
    the same windows (positions, detrend, scaling) as :func:`scipy.signal.welch` over each whole
    segment, summed over all segments."""

    def __init__(self, fs: float, nper: int, overlap: float, window: str, scaling: str):
        self.fs, self.nper, self.window, self.scaling = fs, int(nper), window, scaling
        self.nover = int(overlap * self.nper)
        self.step = max(self.nper - self.nover, 1)
        self.buf = np.zeros(0)
        self.total = None
        self.count = 0
        self.f = None
        self.win = None

    def feed(self, x: np.ndarray, new_segment: bool) -> None:
        if new_segment:
            self.buf = np.zeros(0)
        b = np.concatenate((self.buf, np.asarray(x, dtype=np.float64))) if self.buf.size else np.asarray(x, np.float64)
        k = 0 if b.size < self.nper else 1 + (b.size - self.nper) // self.step
        if k:
            p = self._sum(b, k)
            self.total = p if self.total is None else self.total + p
            self.count += k
            b = b[k * self.step:]
        self.buf = b.copy()

    def _sum(self, b: np.ndarray, k: int) -> np.ndarray:
        """Sum of the k periodograms of the windows at 0, step, ... of ``b``: one
        :func:`scipy.signal.welch` call (detrend "constant", one-sided, its scaling) over them, so
        every window's periodogram is the one a whole-segment call gives."""
        L = (k - 1) * self.step + self.nper
        f, p = signal.welch(b[:L], fs=self.fs, window=self.window, nperseg=self.nper, noverlap=self.nover,
                            detrend="constant", scaling=self.scaling, average="mean")
        self.f = f
        return p * k

    def result(self) -> tuple[np.ndarray, np.ndarray] | None:
        if not self.count:
            return None
        return self.f, self.total / self.count


def welch_length(fs: float, resolution_hz: float, longest: int, name: str) -> int:
    """Window length for a bin spacing, checked against the longest segment
    (:func:`rigpipe.signal.spectra.segment_length`)."""
    return spectra.segment_length(fs, resolution_hz, longest, name=name)


# --------------------------------------------------------------------------- angle domain
class AngleDomain:
    """Uniform-angle samples (``spr`` per revolution) over the whole revolutions of each segment,
    from chunks of (angle, signals) on the uniform grid (:func:`rigpipe.signal.resample.angle_positions`
    and :func:`rigpipe.signal.resample.sample_at`, chunk by chunk with a three-sample carry)."""

    CARRY = 3

    def __init__(self, spr: int, seg_angles: list[tuple[int, float, float]]):
        """``seg_angles``: per segment (samples, first angle, last angle)."""
        self.spr = spr
        self.segs = []
        two_pi = 2 * np.pi
        for n, a_first, a_last in seg_angles:
            a0 = math.ceil(a_first / two_pi) * two_pi
            revs = int(math.floor((a_last - a0) / two_pi))
            self.segs.append((n, a0, revs))
        self.seg = -1

    def start(self, seg: int) -> None:
        self.seg = seg
        self.off = 0                 # segment index of the first sample of the next chunk
        self.k = 0                   # next theta index
        self.c_ang = np.zeros(0)
        self.c_x: dict[str, np.ndarray] = {}

    def revs(self, seg: int) -> int:
        return self.segs[seg][2]

    def feed(self, angle: np.ndarray, xs: dict[str, np.ndarray], last: bool) -> dict[str, np.ndarray]:
        """Angle-domain samples that the data so far determine: {name: x_theta} and the theta indices
        under key ``"_k"``."""
        n_seg, a0, revs = self.segs[self.seg]
        c = self.c_ang.size
        ang = np.concatenate((self.c_ang, angle))
        base = self.off - c                             # segment index of ang[0]
        kmax = revs * self.spr if revs >= 1 else 0
        out: dict[str, np.ndarray] = {}
        if kmax > self.k:
            theta = a0 + np.arange(self.k, kmax, dtype=np.float64) * (2 * np.pi / self.spr)
            pos = np.interp(theta, ang, np.arange(ang.size, dtype=np.float64) + base)
            if not last:                                 # complete stencils only: i + 2 within the data
                usable = int(np.searchsorted(pos, base + ang.size - 3, side="right"))
                usable = min(usable, int(np.searchsorted(theta, ang[-1], side="right")))
                theta, pos = theta[:usable], pos[:usable]
            i = np.clip(np.floor(pos).astype(np.int64), 1, n_seg - 3)
            u = pos - i
            li = i - base
            um, u1, u2 = u + 1.0, u - 1.0, u - 2.0
            for name, x in xs.items():
                cx = self.c_x.get(name, np.zeros(0))
                xx = np.concatenate((cx, np.asarray(x, np.float64))) if cx.size else np.asarray(x, np.float64)
                xm, x0, x1, x2 = xx[li - 1], xx[li], xx[li + 1], xx[li + 2]
                # resample.sample_at's expression, term for term (the same rounding as over the segment)
                out[name] = (-xm * u * u1 * u2 / 6.0 + x0 * um * u1 * u2 / 2.0
                             - x1 * um * u * u2 / 2.0 + x2 * um * u * u1 / 6.0)
            out["_k"] = np.arange(self.k, self.k + theta.size)
            self.k += theta.size
        keep = min(self.CARRY + 1, ang.size)
        self.c_ang = ang[-keep:].copy()
        for name, x in xs.items():
            x = np.asarray(x, np.float64)
            self.c_x[name] = (np.concatenate((self.c_x.get(name, np.zeros(0)), x)) if x.size < keep else x)[-keep:].copy()
        self.off += angle.size
        return out


# --------------------------------------------------------------------------- trends
TREND_DOC = ("one row per interval of trend_interval_s (time_s: s since time_origin_ns, the interval's "
             "centre; <signal>_rms: RMS of the fluctuation about the interval mean; <signal>_h<k>: amplitude "
             "of mesh harmonic k by projection on the measured mesh phase, Hann-weighted)")


class Trends:
    """Metrics over time: one row per interval ``[T0 + i·T, T0 + (i+1)·T)`` of the grid times."""

    def __init__(self, T: float, t0: float, signals: list[str], harmonics: int, teeth: tuple[int, int],
                 mesh_hz: float, max_hz: float):
        self.T, self.t0, self.signals = float(T), float(t0), list(signals)
        self.h = [k for k in range(1, harmonics + 1) if k * mesh_hz <= max_hz]
        self.zp, self.zg = teeth
        self.mesh_hz = mesh_hz
        self.acc: dict[int, dict[str, Any]] = {}
        self.shift: dict[str, float] = {}

    def feed(self, chunk: dict[str, np.ndarray]) -> None:
        t = chunk["time_s"]
        if t.size == 0:
            return
        idx = np.floor((t - self.t0) / self.T).astype(np.int64)
        i0 = int(idx[0])
        rel = idx - i0
        nb = int(rel[-1]) + 1
        cnt = np.bincount(rel, minlength=nb).astype(np.float64)
        if "pinion_angle_rad" in chunk:
            phase = chunk["pinion_angle_rad"] * self.zp
        elif "gear_angle_rad" in chunk:
            phase = chunk["gear_angle_rad"] * self.zg
        else:
            phase = 2 * np.pi * self.mesh_hz * t
        w = np.sin(np.pi * ((t - self.t0) / self.T - idx)) ** 2            # Hann over the nominal interval
        cols: dict[str, np.ndarray] = {"n": cnt, "tmin": None, "tmax": None,
                                       "w": np.bincount(rel, weights=w, minlength=nb)}
        tmin = np.full(nb, np.inf)
        tmax = np.full(nb, -np.inf)
        np.minimum.at(tmin, rel, t)
        np.maximum.at(tmax, rel, t)
        cols["tmin"], cols["tmax"] = tmin, tmax
        for sp in ("pinion_speed_rpm", "gear_speed_rpm"):
            if sp in chunk:
                cols[sp] = np.bincount(rel, weights=chunk[sp], minlength=nb)
        cs = {k: (np.cos(k * phase), np.sin(k * phase)) for k in self.h}
        for name in self.signals:
            if name not in chunk:
                continue
            x = chunk[name]
            c = self.shift.setdefault(name, float(x[0]))
            d = x - c
            cols[f"{name}:s1"] = np.bincount(rel, weights=d, minlength=nb)
            cols[f"{name}:s2"] = np.bincount(rel, weights=d * d, minlength=nb)
            wx = w * x
            for k, (co, si) in cs.items():
                cols[f"{name}:c{k}"] = np.bincount(rel, weights=wx * co, minlength=nb)
                cols[f"{name}:s{k}"] = np.bincount(rel, weights=wx * si, minlength=nb)
        for j in np.flatnonzero(cnt):
            row = self.acc.get(i0 + int(j))
            vals = {k: float(v[j]) for k, v in cols.items()}
            if row is None:
                self.acc[i0 + int(j)] = vals
            else:
                for k, v in vals.items():
                    row[k] = min(row[k], v) if k == "tmin" else max(row[k], v) if k == "tmax" else row.get(k, 0.0) + v

    def table(self) -> dict[str, np.ndarray]:
        keys = sorted(self.acc)
        rows = [self.acc[k] for k in keys]
        out: dict[str, list] = {"t_start_s": [], "t_end_s": [], "time_s": []}
        for sp in ("pinion_speed_rpm", "gear_speed_rpm"):
            if rows and sp in rows[0]:
                out[sp] = []
        for name in self.signals:
            if rows and f"{name}:s1" in rows[0]:
                out[f"{name}_rms"] = []
                for k in self.h:
                    out[f"{name}_h{k}"] = []
        for r in rows:
            n = r["n"]
            out["t_start_s"].append(r["tmin"])
            out["t_end_s"].append(r["tmax"])
            out["time_s"].append(0.5 * (r["tmin"] + r["tmax"]))
            for sp in ("pinion_speed_rpm", "gear_speed_rpm"):
                if sp in out:
                    out[sp].append(r[sp] / n)
            for name in self.signals:
                if f"{name}_rms" not in out:
                    continue
                m1 = r[f"{name}:s1"] / n
                out[f"{name}_rms"].append(math.sqrt(max(r[f"{name}:s2"] / n - m1 * m1, 0.0)))
                for k in self.h:
                    out[f"{name}_h{k}"].append(2.0 * math.hypot(r[f"{name}:c{k}"], r[f"{name}:s{k}"]) / r["w"]
                                               if r["w"] > 0 else float("nan"))
        return {k: np.asarray(v, dtype=np.float64) for k, v in out.items()}


def add_scalar_means(table: dict[str, np.ndarray], scalars: dict[str, tuple[np.ndarray, np.ndarray]]) -> None:
    """``<sensor>_mean`` per trend row from slow scalar channels (times s, SI values), over
    [t_start_s, t_end_s] (NaN where the interval holds no sample)."""
    a, b = table["t_start_s"], table["t_end_s"]
    for name, (t, v) in scalars.items():
        ok = np.isfinite(v)
        t, v = t[ok], v[ok]
        c = np.concatenate(([0.0], np.cumsum(v)))
        lo = np.searchsorted(t, a, side="left")
        hi = np.searchsorted(t, b, side="right")
        n = hi - lo
        with np.errstate(invalid="ignore", divide="ignore"):
            table[f"{name}_mean"] = np.where(n > 0, (c[hi] - c[lo]) / np.maximum(n, 1), np.nan)


def trends_summary(table: dict[str, np.ndarray], interval_s: float) -> dict:
    """What ``metrics.json`` says of the trends: interval, rows, and per column first / last /
    min / max (drift over the record: run-in, thermal drift)."""
    cols = {}
    for k, v in table.items():
        if k in ("t_start_s", "t_end_s", "time_s") or v.size == 0:
            continue
        f = v[np.isfinite(v)]
        if f.size:
            cols[k] = {"first": float(f[0]), "last": float(f[-1]), "min": float(f.min()), "max": float(f.max())}
    return {"file": "trends.parquet", "interval_s": float(interval_s), "rows": int(table["time_s"].size),
            "about": TREND_DOC, "columns": cols}


# --------------------------------------------------------------------------- the finisher
class Finisher:
    """All metrics, spectra and trends of :func:`rigpipe.derive.apply_chain` from chunks.

    Parameters
    ----------
    ch : resolved chain; want : outputs; teeth; fs
    seg_sizes : samples of each analysed segment (in order)
    seg_angles : {shaft: [(samples, first angle, last angle) per segment]}
    speed_range : (min, max) of the reference speed (rpm) for the speed bins, or None
    ref : reference shaft ("pinion" / "gear") or None
    floors : closed-form noise floors {signal: value}
    """

    def __init__(self, ch, want, teeth, fs, seg_sizes, seg_angles, speed_range, ref, floors, trend_t0):
        self.ch, self.want, self.teeth, self.fs = ch, want, teeth, fs
        self.seg_sizes = list(seg_sizes)
        self.ref = ref
        self.floors = floors
        self.mom: dict[str, Moments] = {}
        self.amp: dict[str, Welch] = {}
        self.psd: dict[str, Welch] = {}
        self.names: list[str] | None = None
        longest = max(self.seg_sizes)
        self.nper = None
        self.nper_err = None
        try:
            self.nper = welch_length(fs, ch.resolution_hz, longest, "signal")
        except InputError as exc:
            self.nper_err = exc
        self.seg = -1
        self.shafts = [s for s in ("pinion", "gear") if s in seg_angles] if want & {"tsa", "order"} else []
        self.ad: dict[str, AngleDomain] = {}
        self.spr: dict[str, int] = {}
        for s in self.shafts:
            self.spr[s] = int(2 * round(fs / ch.shaft_hz[s] / 2))
            self.ad[s] = AngleDomain(self.spr[s], seg_angles[s])
        self.tsa: dict[tuple[str, str], np.ndarray] = {}
        self.order: dict[tuple[str, str], Welch] = {}
        self.order_nper: dict[str, int | InputError] = {}
        for s in self.shafts:
            longest_th = max(r * self.spr[s] for _, _, r in self.ad[s].segs)
            try:
                if longest_th < 1:
                    raise InputError(f"{s} angle: less than one whole revolution for angle-domain resampling")
                self.order_nper[s] = spectra.segment_length(float(self.spr[s]), ch.order_resolution, longest_th,
                                                            name=f"{s} order spectrum")
            except InputError as exc:
                self.order_nper[s] = exc
        self.edges = None
        if speed_range is not None and ref is not None:
            self.edges = speed_bin_edges(ch.speed_bins, *speed_range)
        self.bins: dict[str, SpeedBinnedRMS] = {}
        # stationarity: the one-revolution moving average of the reference speed within each segment
        self.win = max(int(round(fs / ch.shaft_hz[ref])), 1) if ref else 1
        self.slow_lo, self.slow_hi, self.slow_sum, self.slow_n = math.inf, -math.inf, 0.0, 0
        self.sp_sum, self.sp_n = 0.0, 0
        self.trends = Trends(ch.trend_interval_s, trend_t0, [], ch.harmonics if not ch.reduced else 0, teeth,
                             ch.mesh_hz, ch.cutoff_hz)

    def _start_segment(self, chunk):
        self.seg += 1
        for s in self.shafts:
            self.ad[s].start(self.seg)
        if self.ref:
            self.sp0 = float(chunk[f"{self.ref}_speed_rpm"][0])
            self.sp_carry = np.zeros(0)
            self.seg_sp_sum, self.seg_sp_n, self.seg_slow = 0.0, 0, False

    def feed(self, chunk: dict[str, np.ndarray], new_segment: bool, last: bool) -> None:
        if self.names is None:
            self.names = [k for k in chunk if k.endswith(("_m", "_m_s2")) and k != "time_s"]
            self.trends.signals = list(self.names)
            for n in self.names:
                self.mom[n] = Moments(name=n)
        if new_segment:
            self._start_segment(chunk)
        ch = self.ch
        self.trends.feed(chunk)
        for name in self.names:
            x = chunk[name]
            self.mom[name].add(x)
            if self.nper is not None and "amplitude" in self.want:
                self.amp.setdefault(name, Welch(self.fs, self.nper, ch.overlap, ch.spectrum_window,
                                                "spectrum")).feed(x, new_segment)
            if self.nper is not None and "psd" in self.want:
                self.psd.setdefault(name, Welch(self.fs, self.nper, ch.overlap, ch.psd_window,
                                                "density")).feed(x, new_segment)
            if self.edges is not None:
                self._bins(name, x, chunk[f"{self.ref}_speed_rpm"])
        for s in self.shafts:
            got = self.ad[s].feed(chunk[f"{s}_angle_rad"], {n: chunk[n] for n in self.names}, last)
            if not got:
                continue
            k = got.pop("_k")
            ph = k % self.spr[s]
            for name, xt in got.items():
                acc = self.tsa.setdefault((name, s), np.zeros(self.spr[s]))
                acc += np.bincount(ph, weights=xt, minlength=self.spr[s])
                nper = self.order_nper[s]
                if "order" in self.want and not isinstance(nper, InputError):
                    self.order.setdefault((name, s), Welch(float(self.spr[s]), nper, 0.5, "flattop", "spectrum")
                                          ).feed(xt, int(k[0]) == 0)
        if self.ref:
            self._slow(chunk[f"{self.ref}_speed_rpm"], last)

    def _bins(self, name, x, speed):
        self.bins.setdefault(name, SpeedBinnedRMS(self.edges, name=name)).add(x, speed)

    def _slow(self, sp, last):
        self.sp_sum += float(sp.sum())
        self.sp_n += sp.size
        self.seg_sp_sum += float(sp.sum())
        self.seg_sp_n += sp.size
        win = self.win
        b = np.concatenate((self.sp_carry, sp - self.sp0))
        if b.size >= win:              # every window here ends at a new sample (the carry is win - 1 long)
            c = np.concatenate(([0.0], np.cumsum(b)))
            self._slow_add((c[win:] - c[:-win]) / win + self.sp0)
            self.seg_slow = True
        self.sp_carry = b[b.size - (win - 1):].copy() if win > 1 and b.size > win - 1 else (b.copy() if win > 1 else b[:0])
        if last and not self.seg_slow:          # a segment shorter than one revolution: its mean
            self._slow_add(np.array([self.seg_sp_sum / self.seg_sp_n]))

    def _slow_add(self, v):
        self.slow_lo, self.slow_hi = min(self.slow_lo, float(v.min())), max(self.slow_hi, float(v.max()))
        self.slow_sum += float(v.sum())
        self.slow_n += v.size

    # ------------------------------------------------------------------ results
    def speed_info(self) -> dict:
        if not self.ref:
            return {}
        mean_slow = self.slow_sum / self.slow_n
        var = (self.slow_hi - self.slow_lo) / (2 * abs(mean_slow)) if mean_slow != 0 else float("inf")
        return {"reference": self.ref, "mean_rpm": self.sp_sum / self.sp_n, "min_rpm": self.slow_lo,
                "max_rpm": self.slow_hi, "variation": var}

    def results(self, stationary: bool, nd: dict, rows) -> tuple[dict, list]:
        """(per-signal metrics, spectra frame parts) as :func:`rigpipe.derive.apply_chain` gives them."""
        ch = self.ch
        frames, sig_metrics = [], {}
        for name in self.names or []:
            m = self.mom[name].result()
            m["unit"] = "m" if name.endswith("_m") else "m/s^2"
            if stationary and "amplitude" in self.want:
                if self.nper_err is not None:
                    raise InputError(str(self.nper_err).replace("signal:", f"{name}:", 1))
                f, p = self.amp[name].result()
                amp = np.sqrt(2.0 * p)
                m["harmonics"] = spectra.mesh_harmonics(f, amp, ch.mesh_hz, ch.harmonics, shaft_hz=ch.shaft_hz,
                                                        n_sidebands=ch.n_sidebands, max_hz=ch.cutoff_hz)
                frames.append(rows(name, "amplitude", f, amp, "Hz", m["unit"]))
            if stationary and "psd" in self.want:
                if self.nper_err is not None:
                    raise InputError(str(self.nper_err).replace("signal:", f"{name}:", 1))
                fp, P = self.psd[name].result()
                emp = noise.empirical_floor(fp, P, ch.mesh_hz, ch.cutoff_hz, shaft_hz=ch.shaft_hz,
                                            n_sidebands=ch.n_sidebands)
                nf = {"empirical": emp}
                if name in self.floors:
                    nf["closed_form"] = self.floors[name]
                m["noise_floor"] = nf
                m["snr_db"] = noise.snr_db(m["rms"], max(nf.values()))
                frames.append(rows(name, "psd", fp, P, "Hz", f"({m['unit']})^2/Hz"))
            for s in self.shafts:
                spr = self.spr[s]
                R = sum(r for _, _, r in self.ad[s].segs if r >= 1)
                try:
                    if R < 1:
                        raise InputError(f"{s} angle: less than one whole revolution for angle-domain resampling")
                    if "tsa" in self.want:
                        if R < 2:
                            raise InputError(f"{name}: {R} whole revolution(s); a synchronous average needs at least 2")
                        av = self.tsa[(name, s)] / R
                        th = np.arange(spr, dtype=np.float64) * (2 * np.pi / spr)
                        frames.append(rows(name, f"tsa_{s}", th, av, "rad", m["unit"]))
                        m[f"tsa_{s}_revolutions"] = R
                    if "order" in self.want:
                        nper = self.order_nper[s]
                        if isinstance(nper, InputError):
                            raise nper
                        o, P = self.order[(name, s)].result()
                        frames.append(rows(name, f"order_{s}", o, np.sqrt(2.0 * P), "order", m["unit"]))
                except InputError as exc:
                    nd[f"{name} order/TSA ({s})"] = str(exc)
            if not stationary and self.edges is not None:
                m["speed_binned_rms"] = {k: v.tolist() for k, v in self.bins[name].result().items()}
            sig_metrics[name] = m
        return sig_metrics, frames




# --------------------------------------------------------------------------- axial parts
class AxialBins:
    """Seed 004 §2's split of the probe's axial displacement, accumulated: the quasi-static part
    (the mean), the short-period part (synchronous average over one mesh cycle) and the long-period
    part (over the hunting period of lcm(z_p, z_g) mesh cycles), each as bin means at the mesh phase
    (``bins_per_mesh`` bins per cycle) with linear interpolation between them — the method of
    :func:`rigpipe.signal.loa.axial_components`, with the bin sums added up block by block."""

    def __init__(self, teeth: tuple[int, int], bins_per_mesh: int = 64):
        from rigpipe.signal.loa import hunting_mesh_cycles

        self.teeth = (int(teeth[0]), int(teeth[1]))
        self.L = hunting_mesh_cycles(self.teeth)
        self.bpm = bins_per_mesh
        self.n = 0
        self.sz = 0.0
        self.sums = {1: np.zeros(bins_per_mesh), self.L: np.zeros(bins_per_mesh * self.L)}
        self.cnts = {1: np.zeros(bins_per_mesh), self.L: np.zeros(bins_per_mesh * self.L)}
        self.c_lo, self.c_hi = math.inf, -math.inf

    def cycles(self, pinion_angle: np.ndarray) -> np.ndarray:
        return np.asarray(pinion_angle, dtype=np.float64) * self.teeth[0] / (2 * np.pi)

    def _bin(self, cyc, P):
        nb = self.bpm * P
        phase = np.mod(cyc, P) / P
        return phase, np.minimum((phase * nb).astype(np.int64), nb - 1), nb

    def add(self, z: np.ndarray, pinion_angle: np.ndarray) -> None:
        cyc = self.cycles(pinion_angle)
        self.n += z.size
        self.sz += float(np.sum(z))
        if cyc.size:
            self.c_lo, self.c_hi = min(self.c_lo, float(cyc[0])), max(self.c_hi, float(cyc[-1]))
        for P in self.sums:
            _, b, nb = self._bin(cyc, P)
            self.sums[P] += np.bincount(b, weights=z, minlength=nb)
            self.cnts[P] += np.bincount(b, minlength=nb)

    def merge(self, other: "AxialBins") -> None:
        self.n += other.n
        self.sz += other.sz
        self.c_lo, self.c_hi = min(self.c_lo, other.c_lo), max(self.c_hi, other.c_hi)
        for P in self.sums:
            self.sums[P] += other.sums[P]
            self.cnts[P] += other.cnts[P]

    def model(self) -> dict:
        """Static value, and for the short and (when the record holds two hunting periods) long part
        the bin centres and means; ``why`` when the long part cannot be derived."""
        static = self.sz / self.n
        out = {"static": static, "parts": {}, "why": ""}
        span = self.c_hi - self.c_lo
        periods = [1] + ([self.L] if span >= 2 * self.L else [])
        if span < 2 * self.L:
            out["why"] = (f"the long period is lcm({self.teeth[0]}, {self.teeth[1]}) = {self.L} mesh cycles and the "
                          f"record holds {span:.0f}; at least {2 * self.L} are needed to average it")
        for P in periods:
            cnt, nb = self.cnts[P], self.bpm * P
            full = cnt > 0
            if full.sum() < 0.5 * nb:
                raise InputError(f"axial displacement: too few samples to average over {P} mesh cycle(s) with "
                                 f"{self.bpm} bins per cycle ({int(np.sum(~full))} of {nb} bins empty)")
            m = (self.sums[P][full] - static * cnt[full]) / cnt[full]
            m -= m.mean()
            out["parts"][P] = (((np.arange(nb) + 0.5) / nb)[full], m)
        return out

    def evaluate(self, model: dict, pinion_angle: np.ndarray) -> dict[str, np.ndarray]:
        """``axial_short_m`` and (when derived) ``axial_long_m`` at these samples."""
        cyc = self.cycles(pinion_angle)
        out = {}
        for P, (centers, m) in model["parts"].items():
            phase = np.mod(cyc, P) / P
            out["axial_short_m" if P == 1 else "axial_long_m"] = np.interp(phase, centers, m, period=1.0)
        return out
