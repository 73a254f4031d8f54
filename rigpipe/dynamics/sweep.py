"""Speed sweeps: the RMS of any output against pinion speed, with the
resonance peaks located (as seed 000, Fig. 12: RMS
DTE over 0–6000 r/min, torsional resonance and its harmonic resonances).

All sweeps run through one executor interface (``map(fn, items) -> list``):

- :class:`LocalExecutor` — local processes (default, one per core);
- :class:`DaskExecutor` — a ``dask.distributed`` cluster by scheduler address
  (``tcp://host:8786``) or an existing ``Client``/``LocalCluster``.

The prepared model (stiffness / LTCA computed once for the torque) travels to
the workers; each task runs a chunk of speeds.
"""
from __future__ import annotations

import os
from dataclasses import dataclass, field
from typing import Any, Callable, Iterable, Protocol, Sequence

import numpy as np

from rigpipe.dynamics.outputs import check_meta
from rigpipe.errors import InputError
from rigpipe.executor import DaskExecutor, Executor, LocalExecutor, make_executor  # noqa: F401  (the one executor)

DEFAULT_OUTPUTS = ("dte", "loa_acc", "mesh_force", "acc.z_p", "acc.y_p")


@dataclass
class SweepResult:
    """RMS (fluctuation, mean removed) of each output at each speed, and the peaks.

    Attributes
    ----------
    speeds_rpm : (n,)
    rms : output name -> (n,) RMS in SI units (m, m/s², N)
    mean : output name -> (n,) mean
    peaks : list of dicts {output, speed_rpm, mesh_frequency_Hz, rms, prominence, near_mode_Hz, harmonic}
    natural_frequencies_Hz : of the mean system (what the peaks line up with)
    meta : card, torque, executor, workers, ``not_steady`` (speeds whose steady-state check
        failed), ``steady_not_checked`` (count of speeds the model does not check), ``ltca`` (the
        LTCA configuration and LSTE of the excitation, SimResult.meta["ltca"])
    """

    speeds_rpm: np.ndarray
    rms: dict[str, np.ndarray]
    mean: dict[str, np.ndarray]
    peaks: list[dict]
    natural_frequencies_Hz: np.ndarray
    meta: dict = field(default_factory=dict)

    def to_dict(self) -> dict:
        return {"speeds_rpm": self.speeds_rpm.tolist(), "rms": {k: v.tolist() for k, v in self.rms.items()},
                "mean": {k: v.tolist() for k, v in self.mean.items()}, "peaks": self.peaks,
                "natural_frequencies_Hz": self.natural_frequencies_Hz.tolist(), "meta": self.meta}


def _run_chunk(task):
    model, speeds, outputs, opts = task
    rows = []
    for s in speeds:
        r = check_meta(model.simulate(float(s), **opts))
        row = {"speed_rpm": float(s), "steady": r.meta.get("steady"), "ltca": r.meta.get("ltca")}
        for o in outputs:
            x = r.series(o)
            row[f"rms:{o}"] = r.rms(o)
            row[f"mean:{o}"] = float(np.mean(x))
        rows.append(row)
    return rows


def locate_peaks(speeds_rpm: np.ndarray, values: np.ndarray, z_pinion: int, natural_hz: Iterable[float] = (),
                 rel_prominence: float = 0.05, max_harmonic: int = 4) -> list[dict]:
    """Resonance peaks of an RMS-versus-speed curve (scipy.signal.find_peaks with a
    prominence of ``rel_prominence`` × the curve's range), each matched to the
    natural frequency f_n of the mean system as the h-th mesh harmonic (the lowest h
    that lands within 10 % of a mode, else the closest): resonance when h · f_mesh ≈ f_n (seed 000 Fig. 12: the torsional resonance and
    harmonic resonances below it)."""
    from scipy.signal import find_peaks

    v = np.asarray(values, float)
    if v.size < 3 or not np.all(np.isfinite(v)):
        return []
    prom = rel_prominence * float(np.ptp(v) or 1.0)
    idx, props = find_peaks(v, prominence=prom)
    fn = np.asarray(list(natural_hz), float)
    out = []
    for i, p in zip(idx, props["prominences"]):
        fm = z_pinion * speeds_rpm[i] / 60.0
        best = None
        cands = [(abs(h * fm - f) / f, f, h) for h in range(1, max_harmonic + 1) for f in fn]
        close = [c for c in cands if c[0] < 0.1]
        if close:   # the lowest harmonic that lands within 10 % of a mode (low harmonics dominate)
            best = min(close, key=lambda c: (c[2], c[0]))
        elif cands:
            best = min(cands)
        out.append({"speed_rpm": float(speeds_rpm[i]), "mesh_frequency_Hz": float(fm), "rms": float(v[i]),
                    "prominence": float(p),
                    "near_mode_Hz": None if best is None else float(best[1]),
                    "harmonic": None if best is None else int(best[2]),
                    "mode_mismatch": None if best is None else float(best[0])})
    return sorted(out, key=lambda d: -d["rms"])


def sweep(model, speeds_rpm: Sequence[float], *, outputs: Sequence[str] = DEFAULT_OUTPUTS,
          executor: Executor | None = None, chunks: int | None = None,
          progress: Callable[[int, int], None] | None = None, record_periods: int = 8, **sim_opts) -> SweepResult:
    """RMS of ``outputs`` against pinion speed.

    Parameters
    ----------
    model : a prepared model (``card.prepare(spec, torque)``) with ``simulate``
    speeds_rpm : pinion speeds
    outputs : SimResult output names (``dte``, ``loa_acc``, ``mesh_force``, ``acc.z_p``, ...)
    executor : LocalExecutor (default) or DaskExecutor
    chunks : number of tasks (default 4 per worker)
    record_periods : steady excitation periods recorded per speed
    """
    speeds = np.asarray(list(speeds_rpm), float)
    if speeds.size == 0 or np.any(~np.isfinite(speeds)) or np.any(speeds <= 0):
        raise InputError("sweep: speeds must be positive finite numbers (rpm)")
    ex = executor or LocalExecutor()
    nchunk = chunks or min(speeds.size, 4 * ex.workers)
    # interleave speeds so that slow (low-speed) points spread over the chunks
    order = np.argsort(speeds)
    groups = [order[i::nchunk] for i in range(nchunk)]
    opts = dict(sim_opts)
    opts.setdefault("record_periods", record_periods)
    cache = getattr(model, "_cache", None)
    if isinstance(cache, dict):
        cache.clear()  # do not ship assembled systems; workers rebuild them
    tasks = [(model, speeds[g].tolist(), tuple(outputs), opts) for g in groups if len(g)]
    results = ex.map(_run_chunk, tasks, progress=progress)
    rows = {}
    for g, res in zip([g for g in groups if len(g)], results):
        for i, row in zip(g, res):
            rows[int(i)] = row
    rms = {o: np.array([rows[i][f"rms:{o}"] for i in range(speeds.size)]) for o in outputs}
    mean = {o: np.array([rows[i][f"mean:{o}"] for i in range(speeds.size)]) for o in outputs}
    try:
        fn = model.assembled().natural_frequencies()
    except AttributeError:
        fn = np.array([])
    zp = int(getattr(getattr(model, "geometry", None), "teeth", (1, 1))[0])
    peaks = []
    srt = np.argsort(speeds)
    for o in outputs:
        for pk in locate_peaks(speeds[srt], rms[o][srt], zp, fn):
            peaks.append({"output": o, **pk})
    meta = {"card": getattr(model, "card_name", None), "pinion_torque_Nm": getattr(model, "pinion_torque_Nm", None),
            "executor": type(ex).__name__, "workers": ex.workers, "tasks": len(tasks),
            "not_steady": [float(speeds[i]) for i in range(speeds.size) if rows[i]["steady"] is False],
            "steady_not_checked": sum(rows[i]["steady"] is None for i in range(speeds.size)),
            "ltca": rows[0]["ltca"] if rows else None}
    return SweepResult(speeds, rms, mean, peaks, fn, meta)
