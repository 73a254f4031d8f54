"""Streaming ingest (issue 13, "Read and store in chunks"): ``Reader.iter_blocks`` fragments into
``rigpipe.store_writer`` (one Parquet writer per channel, clean-up with a reorder window).

The reference is twofold: the whole-record path (``read()`` + ``write_store``, one fragment per
channel, the behaviour before streaming) must give the same store column for column and count for
count, and the counts must equal what the generator planned (tests/_foundation_util.messy_recording).
"""
from __future__ import annotations

import json
import os
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pyarrow.parquet as pq
import pytest

from _foundation_util import EPOCH_NS, ROOT, messy_recording, messy_rig
from rigpipe.errors import InputError
from rigpipe.ingest_api import ingest
from rigpipe.io import mcap_reader
from rigpipe.io.mcap_reader import McapReader
from rigpipe.rig import load_rig, parse_rig
from rigpipe.store import Store, write_store

# a few KB between drains: the small recordings below arrive in tens to hundreds of fragments
SMALL_DRAIN = 1 << 13


def _whole(rec: Path, rig, out: Path) -> Store:
    return write_store(McapReader(rec).read(rig), rig, out, rec)


def _streamed(rec: Path, rig, out: Path, monkeypatch) -> Store:
    monkeypatch.setattr(mcap_reader, "_DRAIN_BYTES", SMALL_DRAIN)
    return ingest(rec, rig, out=out, derive=False)


def _same_store(a: Store, b: Store) -> None:
    assert a.channel_names == b.channel_names
    for name in a.channel_names:
        ea, eb = a.manifest["channels"][name], b.manifest["channels"][name]
        assert ea == eb, name                                      # every count, meta, columns
        ta, tb = a.arrays(name), b.arrays(name)
        assert list(ta) == list(tb) == ea["columns"]
        for c in ta:
            assert ta[c].dtype == tb[c].dtype, (name, c)
            np.testing.assert_array_equal(ta[c], tb[c], err_msg=f"{name}.{c}")
        assert a.meta(name) == b.meta(name)
        t = ta["time_ns"]
        assert np.all(np.diff(t) >= 0)                             # sorted (contract), time_ns statistics
        md = pq.ParquetFile(b.path / eb["file"]).metadata
        for g in range(md.num_row_groups):
            assert md.row_group(g).column(0).statistics.has_min_max
    assert a.manifest["reader"] == b.manifest["reader"]
    assert a.manifest["time_origin_ns"] == b.manifest["time_origin_ns"]


@pytest.mark.parametrize("name", ["demo", "seed003_modified"])
def test_streamed_store_equals_whole_record_on_bundled_recordings(name, tmp_path, monkeypatch):
    rec = ROOT / "recordings" / f"{name}.mcap"
    rig_file = ROOT / "recordings" / f"{name}.rig.toml"
    rig = load_rig(rig_file) if rig_file.exists() else parse_rig(McapReader(rec).read_rig_toml(), "rig.toml", ROOT)
    whole = _whole(rec, rig, tmp_path / "whole.rigpipe")
    frags = []
    monkeypatch.setattr(mcap_reader, "_DRAIN_BYTES", SMALL_DRAIN)
    r = McapReader(rec)
    for f in r.iter_blocks(rig):
        frags.append((f.name, f.time_ns.size))
    assert len(frags) > len(whole.channel_names)                   # in pieces (a drain per chunk here)
    assert r.read_info is not None and r.read_info.channels == []
    _same_store(whole, _streamed(rec, rig, tmp_path / "streamed.rigpipe", monkeypatch))


PLAN = dict(seconds=1.2, skip=(9,), dup=(20,), swap=(40,), acc_skip=(6,), acc_dup=(12,),
            acc_nan=(100, 5000, 17_001), acc_sat=(7, 2500, 2501, 29_000))


def test_streamed_store_counts_epoch_drops_duplicates_rollover(tmp_path, monkeypatch):
    rec = tmp_path / "messy.mcap"
    truth = messy_recording(rec, **PLAN)
    rig = parse_rig(messy_rig(), "rig.toml", tmp_path)
    st = _streamed(rec, rig, tmp_path / "s.rigpipe", monkeypatch)
    assert len([f for f in McapReader(rec).iter_blocks(rig) if f.name == "enc_pinion"]) > 10
    for name in ("enc_pinion", "acc_loa"):
        e = st.manifest["channels"][name]
        for k, v in truth[name].items():
            assert e[k] == v, (name, k, e[k], v)
    e = st.manifest["channels"]["enc_pinion"]
    assert e["rollovers_unwrapped"] >= 2 and e["t_start_ns"] > EPOCH_NS - 1   # epoch clock, rolls over twice
    tick = st.arrays("enc_pinion")["tick"]
    assert np.all(np.diff(tick) > 0)                               # unwrapped across fragments
    _same_store(_whole(rec, rig, tmp_path / "w.rigpipe"), st)


def test_late_block_within_the_window_is_sorted_and_counted(tmp_path, monkeypatch):
    rec = tmp_path / "late.mcap"
    truth = messy_recording(rec, seconds=0.6, late=10)             # ~0.45 s late; default window 2 s
    rig = parse_rig(messy_rig(), "rig.toml", tmp_path)
    st = _streamed(rec, rig, tmp_path / "s.rigpipe", monkeypatch)
    e = st.manifest["channels"]["enc_pinion"]
    assert e["out_of_order_fixed"] == 1 and e["missing_edges"] == 0 and e["gaps"] == 0
    assert e["samples"] == truth["enc_pinion"]["samples"]
    _same_store(_whole(rec, rig, tmp_path / "w.rigpipe"), st)


def test_late_block_beyond_the_window_is_one_line_input_error(tmp_path, monkeypatch):
    rec = tmp_path / "late.mcap"
    truth = messy_recording(rec, seconds=0.6, late=10, window_s=0.05)
    rig = parse_rig(messy_rig(0.05), "rig.toml", tmp_path)
    with pytest.raises(InputError) as ei:
        _streamed(rec, rig, tmp_path / "s.rigpipe", monkeypatch)
    msg = str(ei.value)
    assert "\n" not in msg and str(rec) in msg and "channel enc_pinion" in msg
    assert "reorder window of 0.05 s" in msg and "reorder_window_s" in msg
    back = float(re.search(r"arrives ([0-9.e+-]+) s behind", msg).group(1))
    assert back == pytest.approx((truth["t_end_ns"] - truth["late_first_ns"]) * 1e-9, rel=1e-5)
    assert not (tmp_path / "s.rigpipe").exists()
    assert [p.name for p in tmp_path.iterdir() if ".tmp-" in p.name] == []


def _cli(*args, env=None):
    e = dict(os.environ, COLUMNS="80", PYTHONPATH=str(ROOT), **(env or {}))
    return subprocess.run([sys.executable, "-c", "import sys; from rigpipe.cli.main import main; sys.exit(main())",
                           *map(str, args)], capture_output=True, text=True, env=e, timeout=300)


def test_kill_while_streaming_leaves_no_store_and_the_rerun_completes(tmp_path):
    rec = tmp_path / "run.mcap"
    messy_recording(rec, seconds=0.5, skip=(5,), window_s=0.05)    # rows leave the window while reading
    out = tmp_path / "run.rigpipe"
    r = _cli("ingest", rec, "--no-derive", "--quiet", env={"RIGPIPE_TEST_KILL_AT": "store_stream"})
    assert r.returncode == -9, r.stderr                            # killed with channel files half written
    assert not out.exists()
    assert any(p.name.startswith(".run.rigpipe.tmp-") for p in tmp_path.iterdir())
    r = _cli("ingest", rec, "--no-derive", "--quiet")
    assert r.returncode == 0, r.stderr
    assert [p.name for p in tmp_path.iterdir() if ".tmp-" in p.name] == []
    ref = tmp_path / "ref.rigpipe"
    assert _cli("ingest", rec, "--no-derive", "--quiet", "--out", ref).returncode == 0
    a, b = Store.open(out), Store.open(ref)
    assert json.dumps(a.manifest["channels"], sort_keys=True) == json.dumps(b.manifest["channels"], sort_keys=True)
    for n in a.channel_names:
        assert (out / a.manifest["channels"][n]["file"]).read_bytes() == (ref / b.manifest["channels"][n]["file"]).read_bytes()


_PEAK = r"""
import sys, tracemalloc
from pathlib import Path
sys.path.insert(0, {tests!r})
import pyarrow as pa
from _foundation_util import messy_recording
from rigpipe.ingest_api import resolve_rig
from rigpipe.io import mcap_reader
from rigpipe.io.mcap_reader import McapReader
from rigpipe import store_writer
from rigpipe.store import write_store_stream

def store(rec, out):                 # ingest's read -> store path (the input hash, on its thread, left out)
    r = McapReader(rec)
    rig = resolve_rig(r, None)
    write_store_stream(r.iter_blocks(rig), lambda samples: r.read_info, rig, out, rec, input_sha256="0" * 64)

rec = Path({rec!r})
messy_recording(rec, seconds={sec}, edge_rate=100_000.0, acc_rate=10_000.0, block=4096, window_s=0.2,
                chunk_size=1 << 18)
warm = rec.with_name(rec.stem + "-warm.mcap")        # imports and caches outside the measurement
messy_recording(warm, seconds=0.1, window_s=0.2)
store(warm, warm.with_suffix(".rigpipe"))
# the bounds scaled down with the recording: 256 KB per drain, 64 Ki-row row groups, 0.2 s window
mcap_reader._DRAIN_BYTES = 1 << 18
store_writer.ROW_GROUP_ROWS = 1 << 16
pool = pa.default_memory_pool()
tracemalloc.start()
store(rec, rec.with_suffix(".rigpipe"))
print(tracemalloc.get_traced_memory()[1] + pool.max_memory())
"""


def test_peak_memory_of_storing_does_not_grow_with_length(tmp_path):
    # before streaming the peak grew in proportion (whole channels held: 40 s / 10 s ~ 3.9x);
    # the bound 1.3 leaves room for Python's own bookkeeping, the data part is flat
    peaks = {}
    for sec in (10, 40):
        code = _PEAK.format(tests=str(ROOT / "tests"), rec=str(tmp_path / f"r{sec}.mcap"), sec=sec)
        r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300,
                           env=dict(os.environ, PYTHONPATH=str(ROOT)))
        assert r.returncode == 0, r.stderr
        peaks[sec] = int(r.stdout.split()[-1])
    assert peaks[40] < 1.3 * peaks[10], peaks


def test_streamed_store_equals_whole_record_for_ros2_cdr_topics(tmp_path, monkeypatch):
    # JointState (position + velocity), Imu, Vector3Stamped, Float64 and an unmapped topic, lz4 chunks
    from test_foundation_mcap import ROS_RIG, _ros_recording

    rec = tmp_path / "ros.mcap"
    _ros_recording(rec, n=3000)
    rig = parse_rig(ROS_RIG, "rig.toml", tmp_path)
    monkeypatch.setattr(mcap_reader, "_DRAIN_BYTES", SMALL_DRAIN)
    assert len([f for f in McapReader(rec).iter_blocks(rig) if f.name == "imu_acc"]) > 5
    st = _streamed(rec, rig, tmp_path / "s.rigpipe", monkeypatch)
    assert st.manifest["reader"]["unknown"] == {"/unmapped": 3000}
    _same_store(_whole(rec, rig, tmp_path / "w.rigpipe"), st)
