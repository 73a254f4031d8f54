"""recording.rrd of a long record (issue 13, "Rerun for a long record"): metrics over time, a
min/max envelope of every signal over the whole record and full-rate windows, streamed from the
store's files (rigpipe.viz.rerun_log, rigpipe.viz.rrd_plan).

The record is the bench layout of bench/bench_scale.py (its streaming generator, on an epoch
device clock), slowed to 100 rpm with 10 kHz accelerometers so that a 20 s record (longer than
the three default windows of 4 s together) ingests and derives in a few seconds. Every check
reads the .rrd back (rr.chunk.RrdReader) and compares it with the store's Parquet files read
whole with pyarrow and binned with pandas: exact equality (the .rrd holds f64 values and int64
ns, nothing is recomputed in between), no tolerance.
"""
from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pandas as pd
import pyarrow as pa
import pyarrow.parquet as pq
import pytest

from _foundation_util import ROOT
from rigpipe.cli.main import main
from rigpipe.store import Store

sys.path.insert(0, str(ROOT / "bench"))
from bench_scale import generate  # noqa: E402  (the one generator of the bench layout)

SECONDS = 20.0


def _read(path):
    import rerun as rr

    chunks = {}
    for ch in rr.chunk.RrdReader(str(path)).store().stream():
        chunks.setdefault(str(ch.entity_path), []).append(ch)
    return chunks


def _series(chunks, path):
    """(time ns since the origin, value, sample index or None) of an entity, in time order."""
    t, v, s = [], [], []
    for ch in chunks.get(path, []):
        if ch.is_static:
            continue
        rb = ch.to_record_batch()
        col = [n for n in rb.schema.names if "Scalars:scalars" in n]
        if not col:
            continue
        t.append(rb.column("time").to_numpy().astype("timedelta64[ns]").astype(np.int64))
        lst = rb.column(col[0])
        assert (np.diff(lst.offsets.to_numpy()) == 1).all()                 # one scalar per row
        v.append(lst.flatten().to_numpy().astype(np.float64))
        if "sample" in rb.schema.names:
            s.append(rb.column("sample").to_numpy().astype(np.int64))
    if not t:
        return np.zeros(0, np.int64), np.zeros(0), None
    t, v = np.concatenate(t), np.concatenate(v)
    o = np.argsort(t, kind="stable")
    return t[o], v[o], (np.concatenate(s)[o] if s else None)


def _stored(st: Store):
    """Every logged signal of the store, read whole, independently of rerun_log:
    entity path -> (ns since the origin, value)."""
    origin = st.time_origin_ns
    out = {}
    for name, e in st.manifest["channels"].items():
        tab = pq.read_table(st.path / e["file"])
        rel = tab.column("time_ns").to_numpy() - origin
        if "tick" in tab.column_names:
            tick = tab.column("tick").to_numpy()
            out[f"/raw/{name}/edge_interval_us"] = (rel[1:], np.diff(tick) / e["meta"]["counter_clock_hz"] * 1e6)
        else:
            out[f"/raw/{name}/value"] = (rel, tab.column("value").to_numpy().astype(np.float64))
    d = pq.read_table(st.file("derived.parquet"))
    rel = np.round(d.column("time_s").to_numpy() * 1e9).astype(np.int64)
    for path, col in (("/encoders/te_m", "te_m"), ("/encoders/pinion_speed_rpm", "pinion_speed_rpm"),
                      ("/loa/loa_acceleration_m_s2", "loa_acceleration_m_s2"), ("/accelerometers/acc1_m_s2", "acc1_m_s2")):
        out[path] = (rel, d.column(col).to_numpy())
    return out


@pytest.fixture(scope="module")
def long_rec(tmp_path_factory):
    d = tmp_path_factory.mktemp("long")
    rec = d / "long.mcap"
    generate(rec, SECONDS, speed_rpm=100.0, acc_rate_hz=10_000.0)
    out = d / "long.rigpipe"
    assert main(["ingest", str(rec), "--out", str(out), "--quiet"]) == 0
    st = Store.open(out)
    assert st.stage("rrd")["status"] == "done" and st.manifest["derived"].get("error") is None
    return rec, st


def test_plan_recorded_in_manifest_and_rrd(long_rec):
    rec, st = long_rec
    p = st.manifest["rrd"]
    assert p["mode"] == "windows" and p["requested"] is None
    assert p["duration_s"] == pytest.approx(SECONDS, abs=1e-3)
    # 20 s / 2000 bins = 10 ms, a 1-2-5 step
    assert p["envelope_bin_s"] == 0.01
    (a0, b0), (a1, b1), (a2, b2) = p["windows_s"]
    ts = pq.read_table(st.file("derived.parquet"), columns=["time_s"]).column(0).to_numpy()
    # start, middle and end of the derived signals' span (the filters' edges are not derived)
    assert round(a0 * 1e9) == round(ts[0] * 1e9) and round(b2 * 1e9) == round(ts[-1] * 1e9) + 1
    assert a1 < (ts[0] + ts[-1]) / 2 < b1 and 0.05 < ts[0] < 1.0
    assert 0 < b0 - a0 <= 4.0 and (b1 - a1) == pytest.approx(b0 - a0, abs=1e-9)
    text = str(_read(st.file("recording.rrd"))["/docs/rrd"][0].to_record_batch().to_pylist())
    assert "full-rate windows" in text and "bins of 0.01 s" in text and f"{a1:.3f}" in text


def test_envelope_is_the_min_max_per_bin_of_the_stored_signal(long_rec):
    rec, st = long_rec
    _check_envelope(st, _read(st.file("recording.rrd")))


def test_envelope_and_windows_do_not_depend_on_the_batches(long_rec, tmp_path, monkeypatch):
    # 997-row batches: bins and windows straddle thousands of batch boundaries
    from rigpipe.viz import rerun_log

    rec, st = long_rec
    monkeypatch.setattr(rerun_log, "BATCH_ROWS", 997)
    chunks = _read(rerun_log.write_recording(st.path, None, tmp_path / "b.rrd"))
    _check_envelope(st, chunks)
    _check_windows(st, chunks)


def _check_envelope(st, chunks):
    bin_ns = round(st.manifest["rrd"]["envelope_bin_s"] * 1e9)
    for path, (t, y) in _stored(st).items():
        ok = np.isfinite(y)
        df = pd.DataFrame({"b": t[ok] // bin_ns, "y": y[ok]}).groupby("b")["y"].agg(["min", "max"])
        exp_t = df.index.to_numpy() * bin_ns + bin_ns // 2                   # the bin's centre
        for side in ("min", "max"):
            tt, vv, ss = _series(chunks, f"{path}/{side}")
            assert ss is None, path                                         # envelope points are no samples
            np.testing.assert_array_equal(tt, exp_t, err_msg=f"{path}/{side}")
            np.testing.assert_array_equal(vv, df[side].to_numpy(), err_msg=f"{path}/{side}")
        assert 1900 <= df.shape[0] <= 2001          # ~a few thousand points (derived: from the grid start)


def test_windows_hold_exactly_the_stored_samples(long_rec):
    rec, st = long_rec
    _check_windows(st, _read(st.file("recording.rrd")))


def _check_windows(st, chunks):
    wins = [(round(a * 1e9), round(b * 1e9)) for a, b in st.manifest["rrd"]["windows_s"]]
    for path, (t, y) in _stored(st).items():
        tt, vv, ss = _series(chunks, path)
        keep = np.zeros(t.size, bool)
        for a, b in wins:
            k = (t >= a) & (t < b)
            assert k.any(), (path, a, b)
            got = (tt >= a) & (tt < b)
            assert got.sum() == k.sum(), path                               # count
            assert tt[got][0] == t[k][0] and tt[got][-1] == t[k][-1], path  # first / last to the ns
            keep |= k
        np.testing.assert_array_equal(tt, t[keep], err_msg=path)            # nothing outside the windows
        np.testing.assert_array_equal(vv, y[keep], err_msg=path)
        np.testing.assert_array_equal(ss, np.flatnonzero(keep), err_msg=path)   # sample: index in the channel


def test_default_rrd_is_at_most_half_the_input_and_full_is_not(long_rec, tmp_path):
    from rigpipe.viz.rerun_log import write_recording

    rec, st = long_rec
    size_in = rec.stat().st_size
    default = st.file("recording.rrd").stat().st_size
    full = write_recording(st.path, None, tmp_path / "full.rrd", rrd="full").stat().st_size
    assert default <= 0.5 * size_in, (default, size_in)
    assert full > 5 * size_in                      # why: the full-rate .rrd of the bench layout is ~10x
    assert subprocess.run([str(Path(sys.executable).parent / "rerun"), "rrd", "verify", str(st.file("recording.rrd"))],
                          capture_output=True).returncode == 0


def test_full_keeps_every_stored_sample(long_rec, tmp_path):
    from rigpipe.viz.rerun_log import write_recording

    rec, st = long_rec
    chunks = _read(write_recording(st.path, None, tmp_path / "full.rrd", rrd="full"))
    assert not [p for p in chunks if p.endswith(("/min", "/max"))]
    assert "every stored sample" in str(chunks["/docs/rrd"][0].to_record_batch().to_pylist()).lower()
    for path, (t, y) in _stored(st).items():
        tt, vv, ss = _series(chunks, path)
        np.testing.assert_array_equal(tt, t, err_msg=path)
        np.testing.assert_array_equal(vv, y, err_msg=path)
        np.testing.assert_array_equal(ss, np.arange(t.size), err_msg=path)
    for path in ("/raw/acc0/value", "/spectra/loa_acceleration_m_s2", "/docs/rig", "/docs/metrics"):
        assert path in chunks, path


def test_chosen_windows_on_the_cli_and_rewrite(long_rec, tmp_path, capsys):
    rec, st = long_rec
    out = tmp_path / "w.rigpipe"
    shutil.copytree(st.path, out)                  # the same store: only the rrd stage runs again
    assert main(["ingest", str(rec), "--out", str(out), "--quiet", "--rrd-window", "12.5:13.25",
                 "--rrd-window", "3.3:4.1"]) == 0
    s2 = Store.open(out)
    assert s2.manifest["rrd"]["windows_s"] == [[3.3, 4.1], [12.5, 13.25]]
    chunks = _read(s2.file("recording.rrd"))
    t, y = _stored(s2)["/loa/loa_acceleration_m_s2"]
    tt, vv, _ = _series(chunks, "/loa/loa_acceleration_m_s2")
    k = ((t >= 3_300_000_000) & (t < 4_100_000_000)) | ((t >= 12_500_000_000) & (t < 13_250_000_000))
    np.testing.assert_array_equal(tt, t[k])
    np.testing.assert_array_equal(vv, y[k])
    mtime = s2.file("recording.rrd").stat().st_mtime_ns
    assert main(["ingest", str(rec), "--out", str(out), "--quiet"]) == 0           # no options: kept as it is
    assert s2.file("recording.rrd").stat().st_mtime_ns == mtime
    assert main(["ingest", str(rec), "--out", str(out), "--quiet", "--rrd", "full"]) == 0   # other ones: rewritten
    assert Store.open(out).manifest["rrd"]["mode"] == "full"
    tt, _, _ = _series(_read(s2.file("recording.rrd")), "/loa/loa_acceleration_m_s2")
    assert tt.size == t.size


@pytest.mark.parametrize("value, says", [
    ("5:3", "END 3 s must be after START 5 s"),
    ("abc", "expected START:END"),
    ("1:2:3", "expected START:END"),
    ("-1:2", "before the recording start"),
    ("nan:2", "finite"),
    ("40:45", "after the recording's end (20.000 s)"),
    ("15:40", "END 40 s is past the recording's end (20.000 s)"),
])
def test_bad_rrd_window_is_a_one_line_input_error(long_rec, tmp_path, capsys, value, says):
    rec, st = long_rec
    before = st.file("recording.rrd").stat().st_mtime_ns
    rc = main(["ingest", str(rec), "--out", str(st.path), "--rrd-window", value])
    err = capsys.readouterr().err.strip()
    assert rc == 2 and len(err.splitlines()) == 1 and "Traceback" not in err, err
    assert f"--rrd-window {value!r}" in err and says in err, err
    assert st.file("recording.rrd").stat().st_mtime_ns == before                     # nothing rewritten


def test_bad_rrd_mode_and_window_with_full(long_rec, capsys):
    rec, st = long_rec
    assert main(["ingest", str(rec), "--out", str(st.path), "--rrd", "everything"]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "--rrd 'everything': must be one of default, full" in err
    assert main(["derive", str(st.path), "--rrd", "full", "--rrd-window", "1:2"]) == 2
    assert "not with --rrd full" in capsys.readouterr().err


def _write_trends(st: Store, interval_s: float = 1.0) -> pd.DataFrame:
    """A small trends.parquet in the contract's columns (BRIEF, streaming derive), from the
    store's derived signals: per interval, mean speeds and the RMS of TE and LOA acceleration,
    h1 = sqrt(2) x RMS (a stand-in amplitude: this checks the logging, not derive)."""
    d = pq.read_table(st.file("derived.parquet")).to_pandas()
    k = np.floor(d["time_s"] / interval_s).astype(int)
    g = d.groupby(k)
    rows = pd.DataFrame({"t_start_s": g.size().index * interval_s})
    rows["t_end_s"] = rows["t_start_s"] + interval_s
    rows["time_s"] = rows["t_start_s"] + interval_s / 2
    rows["pinion_speed_rpm"] = g["pinion_speed_rpm"].mean().to_numpy()
    rows["gear_speed_rpm"] = g["gear_speed_rpm"].mean().to_numpy()
    for c in ("te_m", "loa_acceleration_m_s2"):
        rows[f"{c}_rms"] = g[c].std(ddof=0).to_numpy()
        rows[f"{c}_h1"] = np.sqrt(2) * rows[f"{c}_rms"]
    rows.loc[3, "te_m_h1"] = np.nan                       # an interval without a value is left out
    pq.write_table(pa.Table.from_pandas(rows, preserve_index=False), st.file("trends.parquet"))
    return rows


def test_metrics_over_time_from_trends_parquet(long_rec, tmp_path):
    from rigpipe.viz.rerun_log import write_recording

    rec, st = long_rec
    rows = _write_trends(st)
    try:
        chunks = _read(write_recording(st.path, None, tmp_path / "t.rrd"))
    finally:
        st.file("trends.parquet").unlink()
    for path, col in (("/trends/speed/pinion_speed_rpm", "pinion_speed_rpm"), ("/trends/rms/te_m_rms", "te_m_rms"),
                      ("/trends/harmonics/te_m_h1", "te_m_h1"),
                      ("/trends/harmonics/loa_acceleration_m_s2_h1", "loa_acceleration_m_s2_h1")):
        tt, vv, _ = _series(chunks, path)
        ok = np.isfinite(rows[col].to_numpy())
        np.testing.assert_array_equal(tt, np.round(rows["time_s"].to_numpy()[ok] * 1e9).astype(np.int64))
        np.testing.assert_array_equal(vv, rows[col].to_numpy()[ok])
    assert _series(chunks, "/trends/harmonics/te_m_h1")[0].size == rows.shape[0] - 1
    import rerun as rr

    bp = rr.chunk.RrdReader(str(tmp_path / "t.rrd")).blueprints()
    assert len(bp) == 1
    assert "/trends/speed" not in _read(st.file("recording.rrd"))          # absent trends.parquet: skipped


def test_bench_scale_runs(tmp_path):
    """bench/bench_scale.py end to end on 0.6 s of the bench layout (it must not rot)."""
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    p = subprocess.run([sys.executable, str(ROOT / "bench" / "bench_scale.py"), "--minutes", "0.01", "--tiny",
                        "--keep", str(tmp_path)], capture_output=True, text=True, env=env, cwd=ROOT, timeout=600)
    assert p.returncode == 0, p.stderr[-2000:]
    assert "floor:" in p.stdout and "ingest:" in p.stdout and "x the floor" in p.stdout, p.stdout
    assert f"({ROOT / 'rigpipe' / '__init__.py'})" in p.stdout           # the checkout it was given
    st = Store.open(tmp_path / "scale_0.01min.rigpipe")
    assert st.stage("rrd")["status"] == "done"
    assert json.loads((tmp_path / "scale_0.01min.rigpipe" / "manifest.json").read_text())["rrd"]["mode"] == "full"
