"""``compare`` for a run-up or run-down: the model swept over the measured speed trace.

1. The measured run-up (``metrics.json`` ``runup``, ``runup.parquet``; rigpipe.runup) and its
   speed trace: the derived reference-shaft angle at each whole revolution, speed = 1 rev / Δt,
   held constant over the chain's trimmed filter start-up at either end.
2. The torque: the torque channel's mean over the analysis window, else the rig description
   (:func:`rigpipe.compare.operating.measure_operating_point`, unsteady allowed).
3. The model (the card with the recording's pair, or the card's with ``use_card_pair``) at that
   torque, swept over the trace's speed range: its steady states played back along the trace
   (:func:`rigpipe.dynamics.runup_sim.quasi_static_runup`); the sweep's RMS peaks are what
   ``rigpipe sim sweep`` reports.
4. What each sensor sees of it (:func:`rigpipe.compare.run.through_chain`, rigpipe.sensing),
   through the stored chain (``unsteady="bin"``), then the same order tracking
   (:func:`rigpipe.runup.analyse`) with the measured settings (revolutions per window, overlap).
5. Resonances paired per signal and order by speed (nearest first, each once, at most
   :data:`MATCH_REL` × the speed apart): rows ``<order>_res_speed`` (rpm) and ``<order>_res_amp``
   (the signal's unit), judged by the card's tolerances ``<quantity>.res_speed`` /
   ``<quantity>.res_amp`` (e.g. ``loa_acc.res_speed = { abs = 30 }``, ``"acc.res_amp" = 0.5``),
   in the one verdict (``compute_verdict``: table ``runup``).
"""
from __future__ import annotations

import json
import math
import time
from typing import Callable

import numpy as np

from rigpipe.errors import InputError

#: measured and simulated resonances further apart than this fraction of the speed are not paired
MATCH_REL = 0.1
#: most rows per (signal, order): its largest resonances
MAX_PAIRS = 2


def speed_trace(t: np.ndarray, angle: np.ndarray, *, margin_s: float, max_points: int = 4000):
    """SpeedProfile of the reference shaft from its derived angle: speed over each whole revolution
    (at most ``max_points`` points, evenly spread), extended by ``margin_s`` at constant speed at
    both ends. Returns (profile, time of the profile's 0 in the measured time base)."""
    from rigpipe.dynamics.runup_sim import SpeedProfile

    t = np.asarray(t, dtype=np.float64)
    a = np.asarray(angle, dtype=np.float64)
    if a[-1] < a[0]:
        a = -a
    two = 2 * math.pi
    k0, k1 = math.ceil(a[0] / two), math.floor(a[-1] / two)
    if k1 - k0 < 2:
        raise InputError("run-up compare: fewer than 2 whole revolutions of the reference shaft")
    marks = two * np.arange(k0, k1 + 1)
    tm = np.interp(marks, a, t)
    rpm = 60.0 / np.diff(tm)
    tc = 0.5 * (tm[1:] + tm[:-1])
    if tc.size > max_points:
        sel = np.linspace(0, tc.size - 1, max_points).round().astype(np.int64)
        tc, rpm = tc[sel], rpm[sel]
    t_lo, t_hi = float(t[0]) - margin_s, float(t[-1]) + margin_s
    tt = np.concatenate(([t_lo], tc, [t_hi]))
    nn = np.concatenate(([rpm[0]], rpm, [rpm[-1]]))
    return SpeedProfile(tt - t_lo, nn, "trace", "the measured speed trace"), t_lo


def _pairs(meas: list[dict], sim: list[dict]) -> list[tuple[dict | None, dict | None]]:
    cand = sorted((abs(m["speed_rpm"] - s["speed_rpm"]), i, j) for i, m in enumerate(meas) for j, s in enumerate(sim)
                  if abs(m["speed_rpm"] - s["speed_rpm"]) <= MATCH_REL * max(m["speed_rpm"], s["speed_rpm"]))
    um, us, out = set(), set(), []
    for _, i, j in cand:
        if i in um or j in us:
            continue
        um.add(i)
        us.add(j)
        out.append((meas[i], sim[j]))
    out += [(m, None) for i, m in enumerate(meas) if i not in um]
    out += [(None, s) for j, s in enumerate(sim) if j not in us]
    out.sort(key=lambda p: -max((p[0] or {}).get("amplitude", 0.0) / max((p[0] or {}).get("baseline", 1.0) or 1.0, 1e-300),
                                (p[1] or {}).get("amplitude", 0.0) / max((p[1] or {}).get("baseline", 1.0) or 1.0, 1e-300)))
    return out[:MAX_PAIRS]


def resonance_rows(meas_res: list[dict], sim_res: list[dict], signals: list[str], labels: list[str], tols) -> list:
    """MetricRows of paired resonances (module doc, step 5)."""
    from rigpipe.compare.run import quantity_of
    from rigpipe.compare.table import MetricRow, lookup_tolerance

    rows = []
    for sig in signals:
        q = quantity_of(sig)
        if q is None:
            continue
        qk, unit = q
        for lb in labels:
            ms = [r for r in meas_res if r["signal"] == sig and r["order_label"] == lb]
            ss = [r for r in sim_res if r["signal"] == sig and r["order_label"] == lb]
            for n, (m, s) in enumerate(_pairs(ms, ss), start=1):
                tag = f"{lb}_res" if n == 1 else f"{lb}_res{n}"
                for what, key, u in (("speed", "speed_rpm", "rpm"), ("amp", "amplitude", unit)):
                    mv = float(m[key]) if m else math.nan
                    sv = float(s[key]) if s else math.nan
                    metric = f"{tag}_{what}"
                    rows.append(MetricRow(qk, metric, u, mv, sv, lookup_tolerance(tols, qk, metric)))
    return rows


def compare_runup(store, card, *, use_card_pair: bool = False, progress: Callable[[float, str], None] | None = None,
                  executor=None):
    """Compare a derived run-up store with a card (module doc); no files written. Returns a
    :class:`rigpipe.compare.table.Comparison` with ``runup`` and ``runup_rows``."""
    import pyarrow.parquet as pq

    from rigpipe.compare.operating import check_validity, measure_operating_point
    from rigpipe.compare.run import (input_hashes, model_summary, recording_times, resolve_pair, software_versions,
                                     through_chain)
    from rigpipe.compare.table import Comparison, parse_tolerances
    from rigpipe.derive import ProcessingChain
    from rigpipe.dynamics.runup_sim import quasi_static_runup
    from rigpipe.runup import analyse, load

    say = progress or (lambda f, w: None)
    timings: dict[str, float] = {}
    rig = store.rig
    m = store.manifest
    chain = ProcessingChain.from_dict(m["processing_chain"])
    meas, meas_cuts, meas_wf = load(store)
    if not meas or meas_cuts is None:
        raise InputError(f"{store.path}: no run-up analysis in the store (the record is steady, or was derived "
                         f"before run-ups were tracked: rigpipe derive {store.path} --unsteady bin)")
    ref = meas["reference"]
    cols = ["time_s", f"{ref}_angle_rad"]
    derived = pq.read_table(store.file("derived.parquet"), columns=cols).to_pandas()
    t = derived["time_s"].to_numpy()
    ang = derived[f"{ref}_angle_rad"].to_numpy()
    zp, zg = (int(v) for v in rig.gear_pair.teeth)
    if ref == "gear":
        ang = ang * zg / zp                       # the pinion's angle: the profile is the pinion speed
    margin = float(chain.trim_s) + 8.0 / float(chain.rate_hz)
    profile, t_lo = speed_trace(t, ang, margin_s=margin)
    say(0.1, "operating point")
    window = (float(t[0]), float(t[-1]))
    op = measure_operating_point(store, window, check_steady=False,
                                 angle=(t, ang, f"derived {ref} angle"))
    spec, pair_source = resolve_pair(card, rig, use_card_pair)
    warnings = check_validity(op, getattr(card, "validity", None), card.name)
    lo, hi = float(profile.rpm.min()), float(profile.rpm.max())
    warnings += [w for w in card.outside_validity(pinion_speed_rpm=lo) + card.outside_validity(pinion_speed_rpm=hi)
                 if w not in warnings]
    tols, eff_tols = parse_tolerances(getattr(card, "tolerances", None), f"{card.path}: tolerances")
    say(0.2, f"sweep {card.name} {lo:.0f}–{hi:.0f} rpm at {op.pinion_torque_Nm:.0f} N·m")
    t0 = time.perf_counter()
    model = card.prepare(spec, op.pinion_torque_Nm)
    rs = quasi_static_runup(model, profile, executor=executor)
    timings["simulate_s"] = time.perf_counter() - t0
    say(0.6, "sensors and chain")
    t1 = time.perf_counter()
    sim_res, sm = through_chain(rs.sim, spec, rig, store, chain, float(np.mean(profile.rpm)), card.name,
                                unsteady="bin", outputs=frozenset())
    names = [s for s in meas["signals"] if s in sim_res.signals]
    sim_ru = analyse(sim_res.signals, sim_res.chain, teeth=(zp, zg), revolutions=meas["settings"]["revolutions"],
                     overlap=meas["settings"]["overlap"], natural_frequencies_hz=rs.natural_frequencies_Hz, names=names)
    timings["chain_s"] = time.perf_counter() - t1
    sim_cuts = sim_ru.cuts.copy()
    sim_cuts["time_s"] = sim_cuts["time_s"] + t_lo           # into the measured time base
    labels = list(meas["orders"])
    rows = resonance_rows(meas["resonances"], sim_ru.metrics["resonances"], names, labels, tols)
    not_compared = [(s, "not modelled: " + dict(sm.not_modelled).get(s.removesuffix("_m_s2").removesuffix("_loa"),
                                                                       "the model gives no such signal"))
                    for s in meas["signals"] if s not in names]
    opd = op.as_dict()
    opd.update(recording_times(m, window))
    opd.update({"speed_min_rpm": lo, "speed_max_rpm": hi, "sweep_rate_rpm_s": meas["sweep"]["sweep_rate_rpm_s"],
                "direction": meas["sweep"]["direction"]})
    model_d = model_summary(card, pair_source, eff_tols)
    inputs = input_hashes(m, card)
    sim_info = {"card": card.name, "model_type": getattr(card, "model_type", ""),
                "duration_s": float(rs.sim.t[-1]), "sample_rate_hz": float(rs.sim.fs),
                "grid_rate_hz": float(chain.rate_hz), "pinion_speed_rpm": float(np.mean(profile.rpm)),
                "pinion_torque_Nm": op.pinion_torque_Nm, "steady": rs.sim.meta.get("steady"),
                "excitation": rs.sim.meta.get("excitation"), "ltca": rs.sim.meta.get("ltca"),
                "quasi_static": True, "grid_speeds": int(rs.speeds_rpm.size),
                "sensor_models": {k: v.formula for k, v in sm.channels.items()}, "warnings": []}
    runup = {"settings": meas["settings"], "orders": meas["orders"], "signals": names, "sweep": meas["sweep"],
             "profile_source": profile.source, "cutoff_hz": float(chain.cutoff_hz),
             "measured_resonances": meas["resonances"], "simulated_resonances": sim_ru.metrics["resonances"],
             "sweep_peaks": rs.peaks, "natural_frequencies_hz": rs.natural_frequencies_Hz.tolist(),
             "sweep_rms": {"speeds_rpm": rs.speeds_rpm.tolist(), **{k: v.tolist() for k, v in rs.rms.items()}},
             "cuts": _cuts_json(meas_cuts, sim_cuts, names, labels),
             "notes": list(meas.get("notes") or []) + [f"simulated side: {n}" for n in sim_ru.notes],
             "_cuts_measured": meas_cuts, "_cuts_simulated": sim_cuts, "_waterfall_measured": meas_wf}
    c = Comparison(recording=str(m["input"]["path"]), model=model_d, operating_point=opd,
                   processing_chain=chain.to_dict(), rows=[], signals={}, not_compared=not_compared,
                   warnings=warnings, versions=software_versions(), inputs=inputs, simulation=sim_info,
                   timings=timings)
    c.runup = runup
    c.runup_rows = rows
    return c


def _cuts_json(meas, sim, names, labels) -> dict:
    """{signal: {order: {measured: [[rpm, amp]...], simulated: [...]}}} (comparison.json)."""
    out: dict = {}
    for sig in names:
        d = {}
        for lb in labels:
            e = {}
            for side, fr in (("measured", meas), ("simulated", sim)):
                g = fr[(fr["signal"] == sig) & (fr["order_label"] == lb)].sort_values("speed_rpm")
                e[side] = [[float(a), None if not math.isfinite(b) else float(b)]
                           for a, b in zip(g["speed_rpm"], g["amplitude"])]
            d[lb] = e
        out[sig] = d
    return out


def runup_json(c) -> dict | None:
    """``c.runup`` without the in-memory frames (for comparison.json)."""
    ru = getattr(c, "runup", None)
    if not ru:
        return None
    return json.loads(json.dumps({k: v for k, v in ru.items() if not k.startswith("_")}, default=str))
