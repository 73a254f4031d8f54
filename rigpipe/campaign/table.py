"""The campaign table: one row per recording, and one per speed bin of a run-up.

Columns (SI values; a derived signal ``<s>`` is one of metrics.json's ``signals``, e.g. ``te_m``,
``loa_acceleration_m_s2``, ``acc_loa_m_s2``):

- ``row_kind`` (``recording`` | ``speed_bin``), ``speed_bin`` (bin number, -1 on a recording row),
  ``speed_lo_rpm`` / ``speed_hi_rpm`` (the bin's edges);
- the conditions: ``variant``, nominal ``speed_rpm`` and ``torque_Nm`` (the campaign file's),
  every other tag of the recording;
- the measured operating point: ``measured_speed_rpm`` (encoder mean; a bin's centre on a bin
  row), ``measured_torque_Nm`` and its ``torque_source`` (torque channel, else the rig description),
  ``speed_min_rpm`` / ``speed_max_rpm``, ``stationary``, ``mesh_frequency_hz``, ``duration_s``;
- per signal: ``<s>_rms`` (RMS of the fluctuation, as compare reports it), ``<s>_p2p``,
  ``<s>_kurtosis``, ``<s>_crest``, ``<s>_h<k>_amp`` / ``<s>_h<k>_freq`` (mesh harmonic k, amplitude in
  the signal's unit, frequency Hz), ``<s>_noise_floor`` (the larger of the empirical and
  closed-form floors, as derive's SNR uses), ``<s>_snr_db``;
- ``resonances`` (JSON text of a run-up's located resonances, when metrics.json has them) and
  ``n_resonances``;
- with ``--model``: ``model_<s>_<metric>`` (the card's value through compare's model path);
- ``status`` (ok | failed), ``error_class``, ``error`` (the outcome), ``derive_error`` (a store that could not
  be derived), ``recording``, ``store``, ``input_sha256``, ``store_hash``, ``derive_hash``,
  ``chain_hash`` (of the processing chain), ``rigpipe_version``.

Written as Parquet and CSV, each atomically (temporary file + rename, :mod:`rigpipe.fsutil`).
"""
from __future__ import annotations

import json
import math
from pathlib import Path

from rigpipe.errors import InputError

#: the fixed leading columns, in order
LEAD = ["row_kind", "speed_bin", "speed_lo_rpm", "speed_hi_rpm", "variant", "speed_rpm", "torque_Nm"]
#: the trailing bookkeeping columns, in order
TAIL = ["status", "error_class", "error", "derive_error", "recording", "store", "input_sha256", "store_hash",
        "derive_hash", "chain_hash", "rigpipe_version"]
DIGEST_KEY = b"rigpipe.campaign"


def _num(v):
    try:
        f = float(v)
    except (TypeError, ValueError):
        return None
    return f if math.isfinite(f) else None


def signal_columns(name: str, s: dict) -> dict:
    """The campaign columns of one derived signal's metrics.json entry."""
    from rigpipe.compare.run import _metric_dict

    row = {f"{name}_{k}": v for k, v in _metric_dict(s).items()}
    nf = [x for x in (s.get("noise_floor") or {}).values() if _num(x) is not None]
    if nf:
        row[f"{name}_noise_floor"] = max(float(x) for x in nf)
    if _num(s.get("snr_db")) is not None:
        row[f"{name}_snr_db"] = float(s["snr_db"])
    return row


def _operating_point(st) -> dict:
    """Measured speed and torque (compare's measurement, steadiness not enforced: run-ups too)."""
    from rigpipe.compare.operating import measure_operating_point

    try:
        op = measure_operating_point(st, check_steady=False)
    except InputError as exc:
        return {"op_error": str(exc)}
    return {"measured_speed_rpm": op.pinion_speed_rpm, "measured_torque_Nm": op.pinion_torque_Nm,
            "torque_source": op.torque_source}


def store_rows(store_path: str | Path) -> list[dict]:
    """The rows of one store: its recording row, then one per speed bin of an unsteady recording."""
    from rigpipe.store import Store, stage_hash

    st = Store.open(store_path)
    m = st.manifest
    stages = m.get("stages") or {}
    base = {"recording": str(m.get("input", {}).get("path", "")), "store": str(st.path),
            "input_sha256": m.get("input", {}).get("sha256"), "store_hash": (stages.get("store") or {}).get("hash"),
            "derive_hash": (stages.get("derive") or {}).get("hash"), "rigpipe_version": m.get("rigpipe_version"),
            "chain_hash": stage_hash(m["processing_chain"]) if m.get("processing_chain") else None}
    mp = st.file("metrics.json")
    if not mp.is_file():
        err = (m.get("derived") or {}).get("error") or (stages.get("derive") or {}).get("error") or "not derived"
        return [{"row_kind": "recording", "speed_bin": -1, **base, "derive_error": err}]
    met = json.loads(mp.read_text())
    sp = met.get("speed") or {}
    row = {"row_kind": "recording", "speed_bin": -1, **_operating_point(st),
           "speed_min_rpm": _num(sp.get("min_rpm")), "speed_max_rpm": _num(sp.get("max_rpm")),
           "stationary": bool(met.get("stationary", True)), "mesh_frequency_hz": _num(met.get("mesh_frequency_hz")),
           "duration_s": _num(met.get("duration_s")), **base}
    row.pop("op_error", None)
    if row.get("measured_speed_rpm") is None:
        row["measured_speed_rpm"] = _num(sp.get("mean_rpm", met.get("pinion_speed_rpm")))
    bins: dict[str, dict] = {}
    for name, s in (met.get("signals") or {}).items():
        row.update(signal_columns(name, s))
        if s.get("speed_binned_rms"):
            bins[name] = s["speed_binned_rms"]
    res = (met.get("runup") or {}).get("resonances") if isinstance(met.get("runup"), dict) else None
    if res is not None:
        row["resonances"] = json.dumps(res, allow_nan=False, default=str)
        row["n_resonances"] = len(res)
    rows = [row]
    if bins:
        first = next(iter(bins.values()))
        for k, (lo, hi) in enumerate(zip(first["speed_lo"], first["speed_hi"])):
            b = {"row_kind": "speed_bin", "speed_bin": k, "speed_lo_rpm": _num(lo), "speed_hi_rpm": _num(hi),
                 "measured_speed_rpm": 0.5 * (float(lo) + float(hi)), "stationary": False, **base}
            for name, sb in bins.items():
                b[f"{name}_rms"] = _num(sb["rms"][k])
                b[f"{name}_samples"] = int(sb["count"][k])
            rows.append(b)
    return rows


def campaign_rows(campaign, outcomes) -> list[dict]:
    """Every row of the campaign: each outcome's store rows (or one failure row) with the
    recording's tags and its status. A tag named like a computed column is an InputError."""
    out = []
    for e, o in zip(campaign.entries, outcomes):
        rows = o.rows or [{"row_kind": "recording", "speed_bin": -1, "recording": str(e.input), "store": str(e.store)}]
        tags = {"variant": e.variant, **{k: v for k, v in e.tags.items() if k != "variant"}}
        for r in rows:
            clash = sorted(set(tags) & (set(r) - {"variant"}))
            if clash:
                raise InputError(f"{e.source}: tag {clash[0]!r}: the name of a campaign table column; rename the tag")
            # the table holds the state of each store (ok | failed); whether this run skipped it is the outcome's
            out.append({**r, **tags, "status": "failed" if o.status == "failed" else "ok",
                        "error_class": o.error_class, "error": o.error})
    return out


def frame(rows: list[dict], tags: list[str] = ()):
    """The rows as a DataFrame in the module's column order: lead, the other tags (``tags``),
    the measured operating point and metrics, the bookkeeping tail."""
    import pandas as pd

    df = pd.DataFrame(rows)
    for c in LEAD + TAIL:
        if c not in df.columns:
            df[c] = None
    tagcols = [c for c in tags if c in df.columns and c not in LEAD]
    rest = [c for c in df.columns if c not in LEAD and c not in TAIL and c not in tagcols]
    df = df[LEAD + tagcols + sorted(rest, key=lambda c: (_is_metric(c), c.startswith("model_"))) + TAIL]
    for c in ("speed_rpm", "torque_Nm", "speed_lo_rpm", "speed_hi_rpm"):
        df[c] = pd.to_numeric(df[c], errors="coerce")
    df["speed_bin"] = df["speed_bin"].fillna(-1).astype("int64")
    for c in ("variant", "status", "error_class", "error", "derive_error"):
        df[c] = df[c].fillna("").astype(str)
    return df


def _is_metric(col: str) -> bool:
    return any(col.endswith(s) for s in ("_rms", "_p2p", "_kurtosis", "_crest", "_amp", "_freq", "_noise_floor",
                                         "_snr_db", "_samples")) or col in ("resonances", "n_resonances") \
        or col.startswith("model_")


def digest(df, settings: dict) -> str:
    """SHA-256 over the table's CSV text and the report settings: an unchanged campaign need not be
    rewritten (rows read back from an earlier table give the same text as rows made afresh)."""
    import hashlib

    text = df.to_csv(index=False, float_format="%.9g") + json.dumps(settings, sort_keys=True, default=str)
    return hashlib.sha256(text.encode()).hexdigest()


def write_table(df, folder: str | Path, stem: str = "campaign", meta: dict | None = None) -> dict[str, str]:
    """``<stem>.parquet`` and ``<stem>.csv`` in ``folder``, each atomically; ``meta`` goes into the
    Parquet schema metadata (key ``rigpipe.campaign``)."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    from rigpipe.fsutil import atomic_path, output_errors

    folder = Path(folder)
    pq_path, csv_path = folder / f"{stem}.parquet", folder / f"{stem}.csv"
    table = pa.Table.from_pandas(df, preserve_index=False)
    table = table.replace_schema_metadata({**(table.schema.metadata or {}),
                                           DIGEST_KEY: json.dumps(meta or {}, default=str).encode()})
    with output_errors(folder):
        with atomic_path(pq_path) as tmp:
            pq.write_table(table, tmp, compression="zstd")
        with atomic_path(csv_path) as tmp:
            df.to_csv(tmp, index=False, float_format="%.9g")
    return {"parquet": str(pq_path), "csv": str(csv_path)}


def read_previous(path: str | Path) -> tuple[dict, dict[str, list[dict]]]:
    """An earlier campaign table: (its metadata, rows by store path without the outcome and tag
    columns), for reuse when a store is unchanged; ({}, {}) when there is none or it is unreadable."""
    import pyarrow.parquet as pq

    p = Path(path)
    if not p.is_file():
        return {}, {}
    try:
        t = pq.read_table(p)
        meta = json.loads((t.schema.metadata or {}).get(DIGEST_KEY, b"{}"))
        rows = t.to_pylist()
    except Exception:  # noqa: BLE001 - a damaged earlier table is only a lost cache
        return {}, {}
    tagcols = set(meta.get("tag_columns", []))
    by_store: dict[str, list[dict]] = {}
    for r in rows:
        if r.get("status") == "failed":
            continue
        keep = {k: v for k, v in r.items() if k not in tagcols and k not in ("status", "error_class", "error")
                and not k.startswith("model_") and v is not None and not (isinstance(v, float) and math.isnan(v))}
        by_store.setdefault(str(r.get("store")), []).append(keep)
    return meta, by_store
