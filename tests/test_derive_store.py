"""derive_store on a channel store built from a known motion: files, manifest chain,
re-application of the chain (what compare does), bad input, the .rrd and the CLI."""
import json
import math

import numpy as np
import pyarrow.parquet as pq
import pytest

from rigpipe.cli.main import main
from rigpipe.derive import ProcessingChain, apply_chain, base_radii, derive_store, load_chain
from rigpipe.errors import InputError
from rigpipe.io.base import RawChannel, ReadResult
from rigpipe.rig import parse_rig
from rigpipe.signal import metrics
from rigpipe.signal.testsignals import KnownMotion
from rigpipe.store import write_store

from _foundation_util import EPOCH_NS

G = 9.80665
RIG = """
[gear_pair]
teeth = [47, 19]
normal_module_mm = 6.0
normal_pressure_angle_deg = 20.0
helix_angle_deg = 9.91
face_width_mm = 75.0

[operating_point]
pinion_speed_rpm = 1000.0
gear_torque_Nm = 865.0
"""
ENC = """
[[sensors]]
name = "enc_{s}"
kind = "encoder"
shaft = "{s}"
topic = "/enc/{s}"
calibration = {{ lines_per_rev = 18000, counter_clock_hz = 40e6, counter_bits = 32 }}
"""
ACC = """
[[sensors]]
name = "acc_loa"
kind = "accelerometer"
direction = [0.0, 1.0, 0.0]
topic = "/acc"
calibration = { unit = "V", sensitivity_mV_per_g = 100.0 }

[[sensors]]
name = "probe"
kind = "displacement"
direction = "axial"
topic = "/probe"
calibration = { unit = "V", sensitivity_mm_per_V = 0.5 }
"""
DUR = 1.5


def make_store(tmp_path, shafts=("pinion", "gear"), nan_at=None, name="run", origin_ns=EPOCH_NS, drops=None,
               empty=(), dur=None, acc_scale=None, no_index=()):
    """A store of the known motion; every channel stamped on the device clock ``origin_ns`` + t
    (a realistic epoch by default, as rig DAQs stamp). ``drops``: channel -> [(t0, t1) s, ...]
    windows whose samples / edges are lost (dropped blocks: the edge index keeps counting);
    ``empty``: channels recorded with no sample at all; ``dur``: length (s, default DUR);
    ``acc_scale``: callable(t) multiplying the accelerometer's signal (e.g. a step in amplitude);
    ``no_index``: encoder channels recorded without an edge_index column."""
    DUR = globals()["DUR"] if dur is None else dur
    drops = drops or {}

    def lost(name, t_s):
        keep = np.ones(t_s.size, bool)
        for a, b in drops.get(name, ()):
            keep &= ~((t_s >= a) & (t_s < b))
        if name in empty:
            keep[:] = False
        return keep

    from rigpipe.gears.spec import GearPairSpec

    rig = parse_rig(RIG + "".join(ENC.format(s=s) for s in shafts) + ACC, "rig.toml")
    rb = base_radii(rig.gear_pair)
    m = KnownMotion(rb=rb)
    chans = []
    E = m.edges(DUR)
    for s in shafts:
        tick, j = E[s]
        k = lost(f"enc_{s}", tick * 25e-9)
        tick, j = tick[k], j[k]
        cols = {"tick": tick} if f"enc_{s}" in no_index else {"tick": tick, "edge_index": j}
        chans.append(RawChannel(f"enc_{s}", "encoder_edges", origin_ns + tick * 25, cols,
                                "count",
                                {"lines_per_rev": 18000, "counter_clock_hz": 40e6, "shaft": s}))
    fs = 51200.0
    t = np.arange(int(DUR * fs)) / fs
    v = (m.loa(t) * (1.0 if acc_scale is None else acc_scale(t)) / G * 0.1
         + np.random.default_rng(0).normal(0, 1e-4, t.size))                    # 100 mV/g, 1 mV noise
    if nan_at is not None:
        v[nan_at:nan_at + 7] = np.nan
    tn = origin_ns + np.round(t * 1e9).astype(np.int64)
    k = lost("acc_loa", t)
    chans.append(RawChannel("acc_loa", "accelerometer", tn[k], {"value": v[k]}, "V", {"nominal_rate_hz": fs}))
    short = 3e-6 * np.sin(m.pinion_angle(t) * 47)                      # one mesh cycle per 2π/47 of pinion
    k = lost("probe", t)
    chans.append(RawChannel("probe", "displacement", tn[k], {"value": ((50e-6 + short) / 0.5e-3)[k]}, "V",
                            {"nominal_rate_hz": fs}))
    src = tmp_path / f"{name}.bin"
    src.write_bytes(b"synthetic " + name.encode())
    st = write_store(ReadResult(chans), rig, tmp_path / f"{name}.rigpipe", src)
    return st, m


@pytest.fixture(scope="module")
def derived(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("derive")
    st, m = make_store(tmp)
    res = derive_store(st.path)
    return st, m, res


def test_outputs_written_and_chain_in_manifest(derived):
    st, m, res = derived
    for f in ("derived.parquet", "metrics.json", "spectra.parquet"):
        assert (st.path / f).exists()
    assert not list(st.path.glob(".*"))                                  # no temporary left behind
    d = pq.read_table(st.path / "derived.parquet").to_pandas()
    for c in ("time_s", "te_m", "loa_acceleration_m_s2", "acc_loa_m_s2", "axial_displacement_m", "axial_short_m",
              "axial_acceleration_m_s2", "pinion_speed_rpm"):
        assert c in d.columns, c
    ch = load_chain(st.path)
    assert ch == res.chain and ch.cutoff_hz == pytest.approx(3.5 * m.mesh_hz, rel=1e-6)
    mj = json.loads((st.path / "metrics.json").read_text())
    assert mj["signals"]["loa_acceleration_m_s2"]["rms"] == pytest.approx(res.metrics["signals"]["loa_acceleration_m_s2"]["rms"])


def test_store_values_against_truth(derived):
    # LOA within 1 % (issue target); accelerometer calibrated V -> m/s² (100 mV/g), 1 mV noise is
    # 0.1 m/s² white over 25.6 kHz, so 0.03 m/s² in band: within 1 %; probe 0.5 mm/V, static 50 µm
    st, m, res = derived
    t = res.signals["time_s"]
    truth = metrics.rms(m.loa(t))
    assert metrics.rms(res.signals["loa_acceleration_m_s2"]) == pytest.approx(truth, rel=0.01)
    assert metrics.rms(res.signals["acc_loa_m_s2"]) == pytest.approx(truth, rel=0.01)
    assert res.metrics["axial"]["static_m"] == pytest.approx(50e-6, rel=1e-3)
    assert res.metrics["axial"]["short_rms_m"] == pytest.approx(3e-6 / np.sqrt(2), rel=0.02)


def test_chain_reapplied_to_simulated_signals(derived):
    # what compare does: the manifest chain applied to the model's angles (here the truth, sampled
    # at 200 kHz) gives the measured LOA acceleration within 1 % RMS
    st, m, res = derived
    ch = load_chain(st.path)
    t = np.arange(int(DUR * 200e3)) / 200e3
    sim = apply_chain(ch, t, pinion_angle=m.pinion_angle(t), gear_angle=m.gear_angle(t), base_radii=base_radii(
        st.rig.gear_pair), teeth=(47, 19), accelerations={"acc_loa": m.loa(t)})
    assert sim.chain.rate_hz == ch.rate_hz and sim.chain.cutoff_hz == ch.cutoff_hz
    a, b = sim.metrics["signals"], res.metrics["signals"]
    assert a["loa_acceleration_m_s2"]["rms"] == pytest.approx(b["loa_acceleration_m_s2"]["rms"], rel=0.01)
    assert a["acc_loa_m_s2"]["rms"] == pytest.approx(b["acc_loa_m_s2"]["rms"], rel=0.01)


def test_epoch_device_clock_keeps_counter_resolution(derived, tmp_path):
    # Issue 11 §1: the same recording stamped from 0 and from a realistic epoch (1.7e18 ns) gives the
    # same derived signals to the counter's resolution (25 ns), and the accuracy targets hold for
    # both against the independent truth (TE within 0.05 µm RMS, LOA within 1 %). Before the fix
    # the epoch store gave a TE error of 0.078 µm and an LOA error of 13.6 m/s² RMS (0.003 µm and
    # 0.41 m/s² from 0). The origin is in the manifest, derived.parquet and metrics.json.
    st, m, res = derived
    st0, _ = make_store(tmp_path, origin_ns=0, name="zero")
    r0 = derive_store(st0.path, write=False)
    assert st.time_origin_ns == EPOCH_NS and st0.time_origin_ns == 0
    assert res.time_origin_ns == EPOCH_NS and r0.time_origin_ns == 0
    assert np.max(np.abs(res.signals["time_s"] - r0.signals["time_s"])) < 25e-9
    for r in (res, r0):
        t = r.signals["time_s"]
        te = m.te(t)
        d = r.signals["te_m"] - (te - te.mean())
        assert metrics.rms(d - d.mean()) < 0.05e-6
        assert metrics.rms(r.signals["loa_acceleration_m_s2"] - m.loa(t)) < 0.01 * metrics.rms(m.loa(t))
    assert metrics.rms(res.signals["te_m"] - r0.signals["te_m"]) < 1e-12
    md = pq.read_schema(st.path / "derived.parquet").metadata
    assert int(md[b"time_origin_ns"]) == EPOCH_NS
    assert json.loads((st.path / "manifest.json").read_text())["time_origin_ns"] == EPOCH_NS
    assert json.loads((st.path / "metrics.json").read_text())["time_origin_ns"] == EPOCH_NS


#: dropped blocks at odd places, a different one in each channel (s)
DROPS = {"enc_pinion": [(0.3011, 0.3437)], "enc_gear": [(0.6203, 0.6519)], "acc_loa": [(0.9007, 1.0531)],
         "probe": [(0.9007, 1.0531)]}


def test_dropped_blocks_are_gaps_not_corruption(derived, tmp_path, monkeypatch):
    # Issue 11 §2: before, one dropped block per channel made TE RMS 1.96 -> 524 µm, LOA 32.4 -> 101
    # m/s², acc_loa 4.79 -> 593 m/s² on a synth recording, silently. Now the record is split into
    # contiguous segments processed separately; every derived quantity stays on the independent
    # truth (same targets as the clean store: LOA and acc_loa within 1 %, TE within 0.05 µm RMS)
    # and every RMS within 3 % of the clean store's; nothing is derived inside a gap; the gaps, their
    # length and the share excluded are in the metrics, the manifest and the CLI.
    st0, m, clean = derived
    st, _ = make_store(tmp_path, drops=DROPS, name="dropped")
    res = derive_store(st.path)
    t = res.signals["time_s"]
    for win in DROPS.values():
        for a, b in win:
            assert not np.any((t > a) & (t < b))
    truth = m.loa(t)
    assert metrics.rms(res.signals["loa_acceleration_m_s2"]) == pytest.approx(metrics.rms(truth), rel=0.01)
    assert metrics.rms(res.signals["acc_loa_m_s2"]) == pytest.approx(metrics.rms(truth), rel=0.01)
    te = m.te(t)
    d = res.signals["te_m"] - (te - te.mean())
    assert metrics.rms(d - d.mean()) < 0.05e-6                       # one TE offset across the gaps
    for k, v in clean.metrics["signals"].items():
        assert res.metrics["signals"][k]["rms"] == pytest.approx(v["rms"], rel=0.03), k
    assert res.metrics["axial"]["static_m"] == pytest.approx(50e-6, rel=1e-3)
    # uniform steps within each segment, jumps over the gaps
    fs = res.chain.rate_hz
    step = np.diff(t)
    jumps = np.flatnonzero(step > 1.5 / fs)
    assert jumps.size == 3 and np.allclose(np.delete(step, jumps), 1 / fs, rtol=1e-9, atol=0)
    g = res.metrics["gaps"]
    lost = sum(b - a for w in DROPS.values() for a, b in w) - (1.0531 - 0.9007)   # acc and probe: one hole
    assert g["count"] == 3 and g["segments"] == 4
    assert g["total_s"] == pytest.approx(lost, abs=2e-4)              # ± a sample / edge at each edge
    trim = res.chain.trim_s
    assert g["excluded_s"] == pytest.approx(lost + 3 * 2 * trim, abs=3 / fs)
    assert set(g["channels"]) == set(DROPS)
    man = json.loads((st.path / "manifest.json").read_text())["derived"]
    assert man["gaps"]["count"] == 3
    assert any("3 gap(s) in the record" in n for n in res.notes)
    assert not any("graduation" in n for n in res.notes)             # corrected across the gaps too
    # the CLI says it, at 80 columns with stdout a pipe, numbers whole
    from _foundation_util import run_cli

    monkeypatch.setenv("COLUMNS", "80")
    cp = run_cli("derive", str(st.path))
    assert cp.returncode == 0, cp.stderr
    flat = " ".join(cp.stdout.split())
    assert f"gaps 3 gap(s) in the record ({g['total_s']:.4f} s in all" in flat
    assert f"{100 * g['excluded_share']:.1f} % of the 1.500 s record excluded" in flat


def test_no_segment_long_enough_is_an_input_error(derived, tmp_path):
    # a dropped block every 25 ms leaves segments shorter than the filter start-up at both ends
    trim = derived[2].chain.trim_s
    drops = {"acc_loa": [(a, a + 0.004) for a in np.arange(0.002, DUR, 0.004 + 1.5 * trim)]}
    st, _ = make_store(tmp_path, drops=drops, name="holes")
    with pytest.raises(InputError, match=r"no contiguous segment is long enough for the chain: the longest of "
                                         r"\d+ holds 0\.0\d+ s and 0\.0\d+ s of filter start-up is trimmed"):
        derive_store(st.path)


def test_sensor_without_samples_names_it(tmp_path):
    # Issue 11 §5: a rig sensor whose channel has no samples (e.g. its CAN frames on another bus) was
    # an IndexError in derive; now one line naming the sensor, where it comes from and the count
    st, _ = make_store(tmp_path, empty=("enc_gear",), name="empty")
    with pytest.raises(InputError, match=r"rig sensor enc_gear \(topic /enc/gear\): 0 sample\(s\) in the "
                                         r"recording; derive needs at least 4"):
        derive_store(st.path)


def test_bundled_can_rig_ingests_with_a_reduced_chain(tmp_path):
    # Issue 11 §5: the bundled CAN rig (1 kHz position frames, 783 Hz mesh) could never be derived
    # ("derive skipped: cutoff 2741.6 Hz is above the Nyquist frequency 500.0 Hz"). Ingest now derives
    # what such encoders resolve and says what it did not: speeds (the rig runs at 1000 rpm), TE and
    # Δẍ below 400 Hz, no mesh harmonics; the chain is marked reduced in the manifest and metrics.
    from _foundation_util import ROOT

    from rigpipe.ingest_api import ingest

    st = ingest(ROOT / "recordings" / "can_rig.blf", rig=ROOT / "recordings" / "can_rig.rig.toml",
                out=tmp_path / "can.rigpipe")
    man = json.loads((st.path / "manifest.json").read_text())
    assert "error" not in man["derived"] and man["processing_chain"]["reduced"] is True
    mj = json.loads((st.path / "metrics.json").read_text())
    assert mj["reduced"]["cutoff_hz"] == pytest.approx(400.0, abs=0.2) and mj["cutoff_hz"] < mj["mesh_frequency_hz"]
    assert mj["speed"]["mean_rpm"] == pytest.approx(1000.0, rel=0.01)
    assert "mesh harmonics and sidebands" in man["derived"]["not_derived"]
    assert {"te_m", "loa_acceleration_m_s2"} <= set(mj["signals"])
    assert (st.path / "recording.rrd").exists()
    assert main(["derive", str(st.path), "--quiet"]) == 2                  # the full chain: refused, ...
    assert main(["derive", str(st.path), "--reduced", "--quiet"]) == 0     # ... the suggested one works


def test_can_sensors_on_the_wrong_bus_name_the_sensor(tmp_path):
    # Issue 11 §5: CAN position encoders that find no frames (here the rig says bus 2, the log has
    # bus 1) made derive crash with IndexError in resample.source_rate; now one line naming the
    # sensor, its CAN signal and bus, and the count
    from _foundation_util import ROOT

    from rigpipe.ingest_api import ingest

    rig = tmp_path / "can_bus2.rig.toml"
    rig.write_text((ROOT / "recordings" / "can_rig.rig.toml").read_text().replace("bus = 1", "bus = 2"))
    # the CAN reader already refuses a rig-declared sensor with no frames (issue 12), naming the
    # sensor, its message and bus, and where the frames are
    with pytest.raises(InputError, match=r"sensor enc_pinion \(ENC_PINION_POS.Position\): no frames of "
                                         r"ENC_PINION_POS \(0x181\) on bus 2; its 1997 frame\(s\) are on bus 1"):
        ingest(ROOT / "recordings" / "can_rig.blf", rig=rig, out=tmp_path / "bus2.rigpipe", derive=False)
    assert not (tmp_path / "bus2.rigpipe").exists()


def test_missing_gear_encoder(tmp_path):
    st, m = make_store(tmp_path, shafts=("pinion",))
    res = derive_store(st.path)
    assert "te_m" not in res.signals and "pinion_speed_rpm" in res.signals and "acc_loa_m_s2" in res.signals
    assert "no gear encoder" in res.not_derived["loa_acceleration_m_s2"]
    assert "no gear encoder in the rig description" in res.not_derived["gear_speed_rpm"]
    assert json.loads((st.path / "manifest.json").read_text())["derived"]["not_derived"]["te_m"]


def test_nan_run_is_an_input_error(tmp_path):
    st, m = make_store(tmp_path, nan_at=5000)
    with pytest.raises(InputError, match=r"acc_loa: 1 run\(s\) of NaN, 7 sample\(s\) in all; the first at t = 0.0976"):
        derive_store(st.path)
    assert not (st.path / "derived.parquet").exists()


def test_rrd_read_back(derived, tmp_path):
    import rerun as rr

    from rigpipe.viz.rerun_log import write_recording

    st, m, res = derived
    p = write_recording(st.path, res, tmp_path / "r.rrd")
    r = rr.chunk.RrdReader(str(p))
    assert len(r.blueprints()) == 1
    chunks = {}
    for c in r.store().stream():
        chunks.setdefault(str(c.entity_path), []).append(c)
    data = [c for c in chunks["/loa/loa_acceleration_m_s2"] if not c.is_static]
    assert sorted(data[0].timeline_names) == ["sample", "time", "timestamp"]
    col = [n for n in data[0].to_record_batch().schema.names if "Scalars:scalars" in n][0]
    vals = np.concatenate([np.asarray(v) for c in data for v in c.to_record_batch().column(col).to_pylist()])
    np.testing.assert_array_equal(vals, res.signals["loa_acceleration_m_s2"])
    # issue 11 §1: the duration timeline counts from the recording's start (its first device time),
    # the timestamp timeline is the absolute device time, and the grid steps are uniform: the grid
    # period 1e9/47000 = 21276.6 ns rounds to 21276 or 21277 ns (the defect was 20742/20981 ns)
    tns = np.concatenate([c.to_record_batch().column("time").to_numpy().astype("timedelta64[ns]").astype(np.int64)
                          for c in data])
    abs_ns = np.concatenate([c.to_record_batch().column("timestamp").to_numpy().astype("datetime64[ns]")
                             .astype(np.int64) for c in data])
    o = np.argsort(tns)
    tns, abs_ns = tns[o], abs_ns[o]
    assert tns[0] == round(res.signals["time_s"][0] * 1e9) and 0 < tns[0] < 0.05e9
    step = np.diff(tns)
    assert step.min() >= math.floor(1e9 / res.chain.rate_hz) and step.max() <= math.ceil(1e9 / res.chain.rate_hz)
    np.testing.assert_array_equal(abs_ns - tns, np.full(tns.size, EPOCH_NS))
    raw = [c for c in chunks["/raw/acc_loa/value"] if not c.is_static]
    r0 = min(int(c.to_record_batch().column("time").to_numpy().astype("timedelta64[ns]").astype(np.int64).min())
             for c in raw)
    assert r0 == 0                                              # the accelerometer starts the recording
    props = [c.to_record_batch() for c in chunks["/__properties"]]
    starts = [v for b in props if "RecordingInfo:start_time" in b.schema.names
              for v in b.column("RecordingInfo:start_time").to_pylist()]
    assert starts == [[EPOCH_NS]]                               # the recording's start, not the time of writing
    for path in ("/raw/acc_loa/value", "/raw/enc_pinion/edge_interval_us", "/encoders/te_m", "/axial/axial_short_m",
                 "/spectra/loa_acceleration_m_s2", "/docs/rig", "/docs/metrics"):
        assert path in chunks, path
    md = chunks["/docs/metrics"][0].to_record_batch()
    text = str(md.column([n for n in md.schema.names if "TextDocument:text" in n][0]).to_pylist())
    assert "loa_acceleration_m_s2" in text and "kurtosis" in text


def test_cli_json_and_errors(derived, capsys):
    st, m, res = derived
    assert main(["derive", str(st.path), "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["signals"]["te_m"]["rms"] == pytest.approx(res.metrics["signals"]["te_m"]["rms"], rel=1e-9)
    assert main(["derive", str(st.path), "--cutoff-hz", "500", "--quiet"]) == 2
    err = capsys.readouterr().err
    assert "500.0 Hz is below the mesh frequency 783.3 Hz" in err and "Traceback" not in err
    assert main(["derive", str(st.path), "--resolution-hz", "0.1", "--quiet"]) == 2
    assert "too short for a 0.0995 Hz resolution" in capsys.readouterr().err   # 0.1 Hz, FFT-friendly


def test_post_ingest_keeps_store_and_records_why(tmp_path):
    # what ingest runs: a NaN run cannot be derived -> the store stays, the reason is in the manifest
    from rigpipe.ingest_api import _post_ingest

    st, m = make_store(tmp_path, nan_at=100, name="bad")
    assert _post_ingest(st) is None
    assert "run(s) of NaN" in json.loads((st.path / "manifest.json").read_text())["derived"]["error"]
    assert (st.path / "channels").is_dir() and not (st.path / "recording.rrd").exists()
