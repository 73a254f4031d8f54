"""A model's run-up or run-down along a speed profile, built from its steady states (quasi-static).

The prepared model's steady-state response is computed at a grid of speeds across the
profile's range (the points of a speed sweep, through the one executor,
:mod:`rigpipe.executor`), each over one excitation period P = cycles/f_mesh. At a time t of
the profile, with speed n(t) and excitation phase ψ(t) = (z_p/cycles)·∫ n/60 dt, every output is
the steady response at n(t) evaluated at phase ψ(t): linear interpolation between the two
nearest grid speeds, periodic cubic (4-point Lagrange) interpolation in phase. The shaft angles
are the profile's rigid rotation 2π∫n/60 dt (× z_p/z_g for the gear) plus the steady vibration
``dof.theta_*``.

This *quasi-static* response is exact in the limit of a slow sweep; a real sweep lowers the
resonance peaks and moves them in the sweep direction when the time spent in the half-power
band, 2ζf_n/ṙ, is not long against the build-up time 1/(2πζf_n)
(:mod:`rigpipe.signal.orders`, ``dwell_ratio``). It makes the resonance speeds of a synthetic
run-up known: they are the peaks of the same steady states' RMS against speed, which is what
``rigpipe sim sweep`` reports (:func:`rigpipe.dynamics.sweep.locate_peaks` on the same grid).

The speed grid is uniform across the range plus a cluster of points around each speed where
a mesh harmonic h·z_p·n/60 meets a natural frequency of the mean system (h = 1..3), so a
resonance of a few per cent bandwidth is sampled by several points.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Callable, Sequence

import numpy as np

from rigpipe.dynamics.outputs import SimResult
from rigpipe.errors import InputError

#: default number of uniform grid speeds, and points per resonance cluster
GRID_POINTS = 40
CLUSTER_POINTS = 11
#: half-width of a cluster, relative to its resonance speed
CLUSTER_HALF_WIDTH = 0.06


@dataclass
class SpeedProfile:
    """Pinion speed against time, piecewise linear through (``time_s``, ``rpm``) (s from 0, rpm > 0)."""

    time_s: np.ndarray
    rpm: np.ndarray
    kind: str = "trace"
    source: str = ""

    def __post_init__(self):
        t = np.asarray(self.time_s, dtype=np.float64)
        n = np.asarray(self.rpm, dtype=np.float64)
        where = self.source or f"speed profile ({self.kind})"
        if t.ndim != 1 or t.shape != n.shape or t.size < 2:
            raise InputError(f"{where}: need at least 2 (time, rpm) points of equal count (got {t.size} and {n.size})")
        if not (np.all(np.isfinite(t)) and np.all(np.isfinite(n))):
            bad = int(np.flatnonzero(~(np.isfinite(t) & np.isfinite(n)))[0])
            raise InputError(f"{where}: point {bad + 1}: time or rpm is not a finite number")
        if np.any(np.diff(t) <= 0):
            bad = int(np.flatnonzero(np.diff(t) <= 0)[0])
            raise InputError(f"{where}: point {bad + 2}: time {t[bad + 1]:g} s does not increase "
                             f"(previous {t[bad]:g} s)")
        if np.any(n <= 0):
            bad = int(np.flatnonzero(n <= 0)[0])
            raise InputError(f"{where}: point {bad + 1}: speed {n[bad]:g} rpm must be > 0")
        self.time_s, self.rpm = t - t[0], n

    @property
    def duration_s(self) -> float:
        return float(self.time_s[-1])

    @classmethod
    def ramp(cls, n0: float, n1: float, duration_s: float) -> "SpeedProfile":
        """Linear ramp from n0 to n1 rpm (up or down) over ``duration_s``."""
        if not duration_s > 0:
            raise InputError(f"--duration: must be > 0 s for a ramp, got {duration_s}")
        return cls(np.array([0.0, duration_s]), np.array([n0, n1], dtype=float), "ramp", f"ramp {n0:g}->{n1:g} rpm")

    @classmethod
    def steps(cls, levels: Sequence[float], duration_s: float, transition_s: float | None = None) -> "SpeedProfile":
        """Speed steps: each level held for an equal share of ``duration_s``, with linear transitions
        of ``transition_s`` (default 10 % of a share) between them."""
        lv = [float(v) for v in levels]
        if len(lv) < 2:
            raise InputError(f"--steps: need at least 2 speed levels, got {len(lv)}")
        share = duration_s / len(lv)
        tr = 0.1 * share if transition_s is None else float(transition_s)
        if not 0 < tr < share:
            raise InputError(f"--steps: transition {tr:g} s must be > 0 and shorter than a step ({share:g} s)")
        t, n = [0.0], [lv[0]]
        for i, v in enumerate(lv):
            if i:
                t.append(i * share + tr)
                n.append(v)
            t.append((i + 1) * share)
            n.append(v)
        return cls(np.array(t), np.array(n), "steps", f"steps {','.join(f'{v:g}' for v in lv)} rpm")

    @classmethod
    def from_csv(cls, path: str | Path) -> "SpeedProfile":
        """A measured speed trace: CSV with a header naming ``time_s`` and ``rpm`` columns
        (other columns ignored); times relative or absolute (the first is taken as 0)."""
        import csv

        p = Path(path)
        if not p.is_file():
            raise InputError(f"{p}: no such speed-trace file")
        if p.stat().st_size > 200 * 1024 * 1024:
            raise InputError(f"{p}: {p.stat().st_size / 1e6:.0f} MB is too large for a speed trace (limit 200 MB)")
        with p.open(newline="") as fh:
            rd = csv.reader(fh)
            try:
                head = [h.strip().lower() for h in next(rd)]
            except StopIteration:
                raise InputError(f"{p}: empty file; a speed trace needs a header with time_s and rpm") from None
            if "time_s" not in head or "rpm" not in head:
                raise InputError(f"{p}: line 1: header {','.join(head)!r} lacks time_s and rpm columns")
            it, ir = head.index("time_s"), head.index("rpm")
            t, n = [], []
            for ln, row in enumerate(rd, start=2):
                if not row or all(not c.strip() for c in row):
                    continue
                try:
                    t.append(float(row[it]))
                    n.append(float(row[ir]))
                except (ValueError, IndexError):
                    raise InputError(f"{p}: line {ln}: time_s / rpm {row!r} are not two numbers") from None
        return cls(np.array(t), np.array(n), "trace", str(p))

    def speed(self, t: np.ndarray) -> np.ndarray:
        return np.interp(t, self.time_s, self.rpm)

    def revolutions(self, t: np.ndarray) -> np.ndarray:
        """Revolutions turned since t = 0 (exact integral of the piecewise-linear speed)."""
        tk, nk = self.time_s, self.rpm / 60.0
        cum = np.concatenate(([0.0], np.cumsum(0.5 * (nk[1:] + nk[:-1]) * np.diff(tk))))
        t = np.asarray(t, dtype=np.float64)
        i = np.clip(np.searchsorted(tk, t, side="right") - 1, 0, tk.size - 2)
        dt = t - tk[i]
        slope = (nk[i + 1] - nk[i]) / (tk[i + 1] - tk[i])
        return cum[i] + nk[i] * dt + 0.5 * slope * dt * dt

    def to_dict(self) -> dict:
        return {"kind": self.kind, "source": self.source, "time_s": self.time_s.tolist(), "rpm": self.rpm.tolist()}


def speed_grid(n_lo: float, n_hi: float, natural_hz: Sequence[float], z_pinion: int, *, points: int = GRID_POINTS,
               harmonics: int = 3) -> np.ndarray:
    """Uniform speeds across [n_lo, n_hi] plus a cluster around each resonance speed
    60·f_n/(h·z_p) inside it (module doc)."""
    lo, hi = float(min(n_lo, n_hi)), float(max(n_lo, n_hi))
    g = [np.linspace(lo, hi, max(points, 2))]
    for f in natural_hz:
        for h in range(1, harmonics + 1):
            nr = 60.0 * float(f) / (h * z_pinion)
            if lo < nr < hi:
                g.append(np.linspace(nr * (1 - CLUSTER_HALF_WIDTH), nr * (1 + CLUSTER_HALF_WIDTH), CLUSTER_POINTS))
    s = np.unique(np.round(np.clip(np.concatenate(g), lo, hi), 6))
    return s


def _steady_period(task):
    """One excitation period of the steady state at each speed of a chunk, every output on
    ``m`` uniform phase samples (FFT resampling of the periodic record)."""
    model, speeds, m = task
    out = []
    for s in speeds:
        r = model.simulate(float(s), record_periods=1)
        n = int(round((r.t[-1] - r.t[0]) * r.fs)) + 1
        P = float(r.meta.get("excitation_period_s") or 1.0 / float(r.meta["mesh_frequency_Hz"]))
        nP = int(round(P * r.fs))
        if nP > n or nP < 4:
            raise ValueError(f"steady record of {n} samples shorter than one period ({nP})")
        w = 2 * np.pi * float(s) / 60.0
        zp, zg = model.geometry.teeth
        series = {"dof.theta_p_dev": r.theta_p - w * r.t, "dof.theta_g_dev": r.theta_g - w * zp / zg * r.t,
                  "dte": r.dte, "mesh_force": r.mesh_force, "loa_acc": r.loa_acc}
        series.update({f"dof.{k}": v for k, v in r.dof.items()})
        series.update({f"acc.{k}": v for k, v in r.acc.items()})
        series.update({f"bearing.{k}": v for k, v in r.bearing_forces.items()})
        row = {}
        for k, x in series.items():
            X = np.fft.rfft(np.asarray(x[:nP], dtype=np.float64))
            keep = min(X.size, m // 2 + 1)
            Y = np.zeros(m // 2 + 1, dtype=complex)
            Y[:keep] = X[:keep]
            if keep == m // 2 + 1 and m % 2 == 0:
                Y[-1] = Y[-1].real
            row[k] = np.fft.irfft(Y, n=m) * (m / nP)
        out.append({"speed_rpm": float(s), "fs": float(r.fs), "nP": nP, "series": row, "meta": dict(r.meta)})
    return out


@dataclass
class RunupSim:
    """The quasi-static run-up (``sim``, a SimResult on a uniform time grid) and the steady states
    it is made of (``speeds_rpm``, ``rms`` of each output per grid speed, ``peaks``: the sweep's
    resonance peaks, :func:`rigpipe.dynamics.sweep.locate_peaks`)."""

    sim: SimResult
    speeds_rpm: np.ndarray
    rms: dict[str, np.ndarray]
    peaks: list[dict]
    natural_frequencies_Hz: np.ndarray
    profile: SpeedProfile


def _interp_table(table: np.ndarray, jpos: np.ndarray, ppos: np.ndarray) -> np.ndarray:
    """Bilinear-in-speed, periodic-cubic-in-phase lookup of ``table`` (speeds × m phases)."""
    from rigpipe.signal.resample import sample_at

    ns, m = table.shape
    pad = np.concatenate([table[:, -1:], table, table[:, :2]], axis=1).reshape(-1)
    j0 = np.clip(np.floor(jpos).astype(np.int64), 0, max(ns - 2, 0))
    fr = (jpos - j0) if ns > 1 else np.zeros_like(jpos)
    base = ppos + 1.0
    a = sample_at(pad, j0 * (m + 3) + base)
    if ns == 1:
        return a
    b = sample_at(pad, (j0 + 1) * (m + 3) + base)
    return (1.0 - fr) * a + fr * b


def quasi_static_runup(model, profile: SpeedProfile, *, rate_hz: float | None = None, executor=None,
                       speeds_rpm: Sequence[float] | None = None, progress: Callable[[int, int], None] | None = None,
                       max_samples: int = 60_000_000) -> RunupSim:
    """The model's response along ``profile`` (module doc).

    Parameters
    ----------
    model : a prepared model (``card.prepare(spec, torque)``)
    profile : SpeedProfile (pinion speed against time)
    rate_hz : output sample rate (default the steady simulations' highest rate)
    executor : rigpipe.executor executor for the steady states (default local processes)
    speeds_rpm : the grid speeds (default :func:`speed_grid`)
    max_samples : refuse a run-up longer than this many output samples (memory)
    """
    from rigpipe.dynamics.sweep import locate_peaks
    from rigpipe.executor import LocalExecutor

    zp, zg = (int(v) for v in model.geometry.teeth)
    try:
        fn = np.asarray(model.assembled().natural_frequencies(), dtype=float)
    except AttributeError:
        fn = np.array([])
    grid = (np.unique(np.asarray(list(speeds_rpm), dtype=float)) if speeds_rpm is not None
            else speed_grid(profile.rpm.min(), profile.rpm.max(), fn, zp))
    ex = executor or LocalExecutor()
    nch = min(grid.size, 4 * max(ex.workers, 1))
    # phase samples per period: enough for the highest grid speed's own steps (probe one speed)
    probe = _steady_period((model, [float(grid[-1])], 8))[0]
    m = int(2 * math.ceil(max(probe["nP"], 64) / 2))
    groups = [list(range(i, grid.size, nch)) for i in range(nch)]
    res = ex.map(_steady_period, [(model, [float(grid[i]) for i in g], m) for g in groups], progress=progress)
    rows: dict[int, dict] = {}
    for g, rr in zip(groups, res):
        for i, r in zip(g, rr):
            rows[i] = r
    keys = list(rows[0]["series"])
    fs = float(rate_hz) if rate_hz else max(r["fs"] for r in rows.values())
    n = int(math.floor(profile.duration_s * fs)) + 1
    if n > max_samples:
        raise InputError(f"run-up of {profile.duration_s:g} s at {fs:.0f} Hz is {n} samples, more than "
                         f"{max_samples}; shorten it")
    t = np.arange(n, dtype=np.float64) / fs
    rev = profile.revolutions(t)
    spd = profile.speed(t)
    m0 = rows[0]["meta"]
    cycles = float(m0.get("excitation_period_s") or 0) * float(m0["mesh_frequency_Hz"]) or 1.0   # mesh cycles / period
    psi = rev * zp / cycles                       # excitation periods
    ppos = (psi - np.floor(psi)) * m
    jpos = np.interp(spd, grid, np.arange(grid.size, dtype=np.float64))
    table = {k: np.stack([rows[i]["series"][k] for i in range(grid.size)]) for k in keys}
    val = {k: _interp_table(table[k], jpos, ppos) for k in keys}
    theta_p = 2 * np.pi * rev + val.pop("dof.theta_p_dev")
    theta_g = 2 * np.pi * rev * zp / zg + val.pop("dof.theta_g_dev")
    dof = {k[4:]: v for k, v in val.items() if k.startswith("dof.")}
    acc = {k[4:]: v for k, v in val.items() if k.startswith("acc.")}
    bf = {k[8:]: v for k, v in val.items() if k.startswith("bearing.")}
    meta = dict(rows[0]["meta"])
    meta.update({"pinion_speed_rpm": float(np.mean(spd)), "mesh_frequency_Hz": None, "dt_s": 1.0 / fs,
                 "steady": all(r["meta"].get("steady") is not False for r in rows.values()),
                 "steady_check": "quasi-static run-up from steady states (rigpipe.dynamics.runup_sim)",
                 "quasi_static": True, "speed_profile": profile.to_dict(), "grid_speeds_rpm": grid.tolist(),
                 "transient_s": 0.0})
    sim = SimResult(t=t, theta_p=theta_p, theta_g=theta_g, dte=val.pop("dte"), mesh_force=val.pop("mesh_force"),
                    loa_acc=val.pop("loa_acc"), dof=dof, acc=acc, bearing_forces=bf, meta=meta)
    rms = {k: np.array([float(np.std(rows[i]["series"][k])) for i in range(grid.size)])
           for k in ("dte", "loa_acc", "mesh_force") + tuple(f"acc.{a}" for a in acc)}
    peaks = []
    for o, v in rms.items():
        for pk in locate_peaks(grid, v, zp, fn):
            peaks.append({"output": o, **pk})
    return RunupSim(sim, grid, rms, peaks, fn, profile)
