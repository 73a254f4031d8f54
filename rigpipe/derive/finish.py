"""Plumbing of block derive's finish pass: every whole-record metric, spectrum and trend of
:func:`rigpipe.derive.apply_chain` from the blocks' rows fed chunk by chunk in time order, with the
accumulators of :mod:`rigpipe.signal.accumulate` (the one implementation of each):

- summary moments and speed-binned RMS: ``Moments`` / ``SpeedBinnedRMS``;
- Welch averages (amplitude spectrum, PSD): ``AmplitudeSpectrum`` / ``PSD``;
- time-synchronous averages and order spectra: ``TSA`` / ``OrderSpectrum``;
- metrics over time (``trends.parquet``): ``Trends`` (Hann-weighted least-squares fit of the
  mean and the mesh harmonics per interval of a lattice from the recording start).

Chunks do not overlap and never span a segment boundary; the Welch and angle-domain accumulators
count a window (revolution) only when it lies whole in what they are given, so this module hands
them each chunk with a *carry*: the end of the previous chunk of the same segment, long enough to
hold every window and revolution that straddles the boundary (the accumulators count each once).
Here also: the one-revolution moving average of the speed for the stationarity test and the
accumulated axial parts (seed 004 §2).
"""
from __future__ import annotations

import math

import numpy as np

from rigpipe.errors import InputError
from rigpipe.signal import noise, spectra
from rigpipe.signal.accumulate import (PSD, TSA, AmplitudeSpectrum, Moments, OrderSpectrum, SpeedBinnedRMS, Trends,
                                       speed_bin_edges)

_TWO_PI = 2 * np.pi
#: windows a Welch accumulator holds before one scipy call (per accumulator; a derive has one per
#: signal × spectrum × shaft, so the 8 MB default would hold ~0.2 GB: docs/block-derive.md)
BATCH_BYTES = 1e6

TREND_DOC = ("one row per interval of trend_interval_s on a lattice from the recording start (t_start_s: first "
             "sample, t_end_s: last sample + one grid step, time_s: their centre, all s since time_origin_ns; "
             "<signal>_rms: RMS of the fluctuation about the interval mean; <signal>_h<k>: amplitude of mesh "
             "harmonic k from a Hann-weighted least-squares fit of the mean and the harmonics on the measured "
             "mesh phase, exact on partly covered intervals; <sensor>_mean over the analysed times of the interval)")


def trend_table(tr: Trends, scalars: dict[str, tuple[np.ndarray, np.ndarray]] | None = None,
                spans: list[tuple[float, float]] | None = None) -> dict[str, np.ndarray]:
    """Columns of ``trends.parquet`` from a :class:`~rigpipe.signal.accumulate.Trends` accumulator;
    ``scalars`` {name: (times s, SI values)} averaged per interval as ``<name>_mean`` over the
    samples inside ``spans`` (the analysed [first, end) times; a scalar sample in a gap or before
    ``--from`` does not count). A column missing in some rows is NaN there."""
    for name, (t, v) in (scalars or {}).items():
        t = np.asarray(t, dtype=np.float64)
        v = np.asarray(v, dtype=np.float64)
        if spans:
            inside = np.zeros(t.size, dtype=bool)
            for a, b in spans:
                inside |= (t >= a) & (t < b)
            t, v = t[inside], v[inside]
        tr.add_scalar(name, t, v)
    rows = tr.result()["rows"]
    cols: dict[str, None] = {}
    for r in rows:
        cols.update(dict.fromkeys(r))
    if not rows:
        cols = dict.fromkeys(("t_start_s", "t_end_s", "time_s"))
    return {k: np.array([r.get(k, math.nan) for r in rows], dtype=np.float64) for k in cols}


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

    def __init__(self, ch, want, teeth, fs, seg_sizes, seg_angles, speed_range, ref, floors):
        self.ch, self.want, self.teeth, self.fs = ch, want, teeth, fs
        self.seg_sizes = list(seg_sizes)
        bounds = np.cumsum([0] + self.seg_sizes).tolist()
        self.segments = list(zip(bounds[:-1], bounds[1:]))
        self.ref = ref
        self.floors = floors
        self.mom: dict[str, Moments] = {}
        self.amp: dict[str, AmplitudeSpectrum] = {}
        self.psd: dict[str, PSD] = {}
        self.names: list[str] | None = None
        self.nper_err = None
        try:
            spectra.segment_length(fs, ch.resolution_hz, max(self.seg_sizes), name="signal")
        except InputError as exc:
            self.nper_err = exc
        self.seg = -1
        self.pos = 0                              # record index of the next chunk's first sample
        self.carry: dict[str, np.ndarray] = {}    # the end of the previous chunk of this segment
        self.shafts = [s for s in ("pinion", "gear") if s in seg_angles] if want & {"tsa", "order"} else []
        self.spr = {s: int(2 * round(fs / ch.shaft_hz[s] / 2)) for s in self.shafts}
        self.revs = {s: sum(max(int(math.floor((a1 - math.ceil(a0 / _TWO_PI) * _TWO_PI) / _TWO_PI)), 0)
                            for _, a0, a1 in seg_angles[s]) for s in self.shafts}
        self.tsa: dict[tuple[str, str], TSA] = {}
        self.order: dict[tuple[str, str], OrderSpectrum] = {}
        self.order_nper: dict[str, int | InputError] = {}
        for s in self.shafts:
            longest_th = max(max(int(math.floor((a1 - math.ceil(a0 / _TWO_PI) * _TWO_PI) / _TWO_PI)), 0)
                             for _, a0, a1 in seg_angles[s]) * self.spr[s]
            try:
                if longest_th < 1:
                    raise InputError(f"{s} angle: less than one whole revolution for angle-domain resampling")
                self.order_nper[s] = spectra.segment_length(float(self.spr[s]), ch.order_resolution, longest_th,
                                                            name=f"{s} order spectrum")
            except InputError as exc:
                self.order_nper[s] = exc
        # revolutions a chunk's carry must hold for the order spectrum's windows (and the TSA's one)
        self.carry_revs = {s: 1 + (math.ceil((self.order_nper[s] - 1) / self.spr[s])
                                   if isinstance(self.order_nper[s], int) and "order" in want else 0)
                           for s in self.shafts}
        self.edges = None
        if speed_range is not None and ref is not None:
            self.edges = speed_bin_edges(ch.speed_bins, *speed_range)
        self.bins: dict[str, SpeedBinnedRMS] = {}
        # stationarity: the one-revolution moving average of the reference speed within each segment
        self.win = max(int(round(fs / ch.shaft_hz[ref])), 1) if ref else 1
        self.slow_lo, self.slow_hi, self.slow_sum, self.slow_n = math.inf, -math.inf, 0.0, 0
        self.sp_sum, self.sp_n = 0.0, 0
        mesh_k = [k for k in range(1, (ch.harmonics if not ch.reduced else 0) + 1) if k * ch.mesh_hz <= ch.cutoff_hz]
        self.trends = Trends(len(mesh_k), interval_s=ch.trend_interval_s, mesh_hz=ch.mesh_hz)
        self.spans: list[list[float]] = []        # analysed [first, last + 1/fs) time of each segment

    def _start_segment(self, chunk):
        self.seg += 1
        self.pos = self.segments[self.seg][0]
        self.carry = {}
        t = chunk["time_s"]
        self.spans.append([float(t[0]), float(t[0])])
        if self.ref:
            self.sp0 = float(chunk[f"{self.ref}_speed_rpm"][0])
            self.sp_carry = np.zeros(0)
            self.seg_sp_sum, self.seg_sp_n, self.seg_slow = 0.0, 0, False

    def _carried(self, chunk):
        """(record index of the first sample, {column: carry + chunk}) and the new carry kept."""
        c = next(iter(self.carry.values())).size if self.carry else 0
        ext = {k: np.concatenate((self.carry[k], chunk[k])) if c else np.asarray(chunk[k], np.float64)
               for k in self.carry_cols}
        start = self.pos - c
        n = next(iter(ext.values())).size if ext else 0
        keep = self.nper_keep
        for s in self.shafts:                     # the last carry_revs revolutions + the 4-point stencil
            a = ext[f"{s}_angle_rad"]
            i = int(np.searchsorted(a, a[-1] - _TWO_PI * (self.carry_revs[s] + 1), side="left")) - 8
            keep = max(keep, n - max(i, 0))
        keep = min(keep, n)
        self.carry = {k: v[n - keep:].copy() for k, v in ext.items()}
        return start, ext

    def feed(self, chunk: dict[str, np.ndarray], new_segment: bool, last: bool) -> None:
        ch = self.ch
        if self.names is None:
            self.names = [k for k in chunk if k.endswith(("_m", "_m_s2")) and k != "time_s"]
            for n in self.names:
                self.mom[n] = Moments(name=n)
            spec = self.nper_err is None and bool(self.want & {"amplitude", "psd"})
            self.carry_cols = list(self.names) + [f"{s}_angle_rad" for s in self.shafts] if (spec or self.shafts) else []
            self.nper_keep = 0
            for n in self.names:
                if self.nper_err is None and "amplitude" in self.want:
                    self.amp[n] = AmplitudeSpectrum(self.fs, ch.resolution_hz, window=ch.spectrum_window,
                                                    overlap=ch.overlap, segments=self.segments, name=n,
                                                    batch_bytes=BATCH_BYTES)
                    self.nper_keep = max(self.nper_keep, self.amp[n].needs_overlap_samples)
                if self.nper_err is None and "psd" in self.want:
                    self.psd[n] = PSD(self.fs, ch.resolution_hz, window=ch.psd_window, overlap=ch.overlap,
                                      segments=self.segments, name=n, batch_bytes=BATCH_BYTES)
                    self.nper_keep = max(self.nper_keep, self.psd[n].needs_overlap_samples)
                for s in self.shafts:
                    if "tsa" in self.want:
                        self.tsa[(n, s)] = TSA(self.spr[s], self.segments, name=n)
                    if "order" in self.want and isinstance(self.order_nper[s], int):
                        self.order[(n, s)] = OrderSpectrum(self.spr[s], ch.order_resolution, self.segments, name=n,
                                                              batch_bytes=BATCH_BYTES)
        if new_segment:
            self._start_segment(chunk)
        t = chunk["time_s"]
        self.spans[-1][1] = float(t[-1]) + 1.0 / self.fs
        if "pinion_angle_rad" in chunk:
            phase = chunk["pinion_angle_rad"] * self.teeth[0]
        elif "gear_angle_rad" in chunk:
            phase = chunk["gear_angle_rad"] * self.teeth[1]
        else:
            phase = None                          # 2π·mesh_hz·t
        self.trends.add(t, {n: chunk[n] for n in self.names}, mesh_phase=phase,
                        speeds={sp: chunk[sp] for sp in ("pinion_speed_rpm", "gear_speed_rpm") if sp in chunk})
        for name in self.names:
            self.mom[name].add(chunk[name])
            if self.edges is not None:
                self.bins.setdefault(name, SpeedBinnedRMS(self.edges, name=name)).add(
                    chunk[name], chunk[f"{self.ref}_speed_rpm"])
        if self.carry_cols:
            start, ext = self._carried(chunk)
            for name in self.names:
                x = ext[name]
                if name in self.amp:
                    self.amp[name].add(x, start)
                if name in self.psd:
                    self.psd[name].add(x, start)
                for s in self.shafts:
                    a = ext[f"{s}_angle_rad"]
                    if (name, s) in self.tsa:
                        self.tsa[(name, s)].add(x, a, start)
                    if (name, s) in self.order:
                        self.order[(name, s)].add(x, a, start)
        self.pos += t.size
        if self.ref:
            self._slow(chunk[f"{self.ref}_speed_rpm"], last)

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

    def trend_table(self, scalars=None) -> dict[str, np.ndarray]:
        return trend_table(self.trends, scalars, [tuple(s) for s in self.spans])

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
                f, amp = self.amp[name].result()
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
                R = self.revs[s]
                try:
                    if R < 1:
                        raise InputError(f"{s} angle: less than one whole revolution for angle-domain resampling")
                    if "tsa" in self.want:
                        av, R = self.tsa[(name, s)].result()
                        frames.append(rows(name, f"tsa_{s}", self.tsa[(name, s)].theta, av, "rad", m["unit"]))
                        m[f"tsa_{s}_revolutions"] = R
                    if "order" in self.want:
                        nper = self.order_nper[s]
                        if isinstance(nper, InputError):
                            raise nper
                        o, A = self.order[(name, s)].result()
                        frames.append(rows(name, f"order_{s}", o, A, "order", m["unit"]))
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
