"""Block-streamed derive (issue 13, docs/block-derive.md): many small uneven blocks give the
single-block result; --from/--to analyse a part of the record; workers=2 equals workers=1;
trends.parquet; peak memory does not grow with the record's length.

Tolerances and their origin:
- signals 1e-9 of each signal's largest magnitude: the blocks differ from one block only in the
  rounding of the FFT convolutions and of the interpolants' local detrend (measured ≤ 1e-11);
- metrics 1e-9 relative (summation order of the accumulated moments and Welch sums; measured
  ≤ 1e-12), mesh harmonics and spectra 1e-9 of the signal's largest value, the empirical noise
  floor (a level ~1e-4 of the PSD's peak) 1e-6 relative;
- --from/--to against the analytic truth of each half: 1 % on the accelerometer's first mesh
  harmonic (the flat-top amplitude is accurate to 0.1 %, the chain's passband ripple 0.1 %).
"""
import json
import math
import os
import subprocess
import sys

import numpy as np
import pyarrow.parquet as pq
import pytest

from rigpipe.cli.main import main
from rigpipe.derive import derive_store
from rigpipe.errors import InputError

from test_derive_store import G, make_store  # noqa: F401  (shared generator of the derive tests)

HERE = os.path.dirname(__file__)
#: the dropped block (all channels lose it, at different instants per channel, as a real DAQ does)
DROPS = {"enc_pinion": [(0.80, 0.84)], "acc_loa": [(0.81, 0.86)], "probe": [(0.79, 0.83)]}


@pytest.fixture(scope="module")
def pair(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("blocks")
    st, m = make_store(tmp, dur=1.9, drops=DROPS)
    one = derive_store(st.path, write=False, block_s=1000.0)
    many = derive_store(st.path, write=False, block_s=[0.11, 0.29, 0.053])
    return st, m, one, many


def test_many_uneven_blocks_equal_one_block(pair):
    st, m, one, many = pair
    assert one.metrics["blocks"]["count"] == 2                      # one block per segment (the gap)
    assert many.metrics["blocks"]["count"] >= 12
    assert one.metrics["gaps"]["count"] == 1 and one.metrics["segments"]["analysed"] == 2
    assert list(one.signals) == list(many.signals)
    np.testing.assert_array_equal(one.signals["time_s"], many.signals["time_s"])
    for k, v in one.signals.items():
        w = many.signals[k]
        scale = float(np.max(np.abs(v)))
        assert float(np.max(np.abs(v - w))) <= 1e-9 * scale, k


def test_many_uneven_blocks_same_metrics_and_spectra(pair):
    _, _, one, many = pair
    for name, a in one.metrics["signals"].items():
        b = many.metrics["signals"][name]
        for q in ("rms", "std", "peak_to_peak", "kurtosis", "crest_factor"):
            assert b[q] == pytest.approx(a[q], rel=1e-9), (name, q)
        assert abs(b["mean"] - a["mean"]) <= 1e-9 * a["rms"] + 1e-300, name
        assert b["n"] == a["n"]
        ha = np.array([h["amplitude"] for h in a["harmonics"]])
        hb = np.array([h["amplitude"] for h in b["harmonics"]])
        assert np.max(np.abs(ha - hb)) <= 1e-9 * np.max(ha), name
        # the empirical floor sits in the PSD's noise bins, ~1e-4 of its peak: their block-rounding
        # differences (≤ 1e-12 of the peak) are ~1e-8 of the floor
        assert b["noise_floor"]["empirical"] == pytest.approx(a["noise_floor"]["empirical"], rel=1e-6)
    sa, sb = one.spectra, many.spectra
    assert len(sa) == len(sb)
    for kind in sa["kind"].unique():
        x = sa[sa["kind"] == kind]["value"].to_numpy()
        y = sb[sb["kind"] == kind]["value"].to_numpy()
        assert np.max(np.abs(x - y)) <= 1e-9 * np.max(np.abs(x)), kind
    ax_a, ax_b = one.metrics["axial"], many.metrics["axial"]
    for q in ("static_m", "short_rms_m", "residual_rms_m"):
        assert ax_b[q] == pytest.approx(ax_a[q], rel=1e-9), q
    assert many.metrics["speed"]["variation"] == pytest.approx(one.metrics["speed"]["variation"], rel=1e-6)


def test_te_and_loa_still_match_the_known_motion(pair):
    # the block path is not only self-consistent: TE and Δẍ follow the motion the edges were made from
    st, m, one, many = pair
    t = many.signals["time_s"]
    te = m.te(t)
    d = many.signals["te_m"] - (te - te.mean())
    assert float(np.sqrt(np.mean(d * d))) < 0.01 * float(np.sqrt(np.mean(te * te)))
    loa = many.signals["loa_acceleration_m_s2"]
    assert float(np.sqrt(np.mean((loa - m.loa(t)) ** 2))) < 0.02 * float(np.sqrt(np.mean(m.loa(t) ** 2)))


def test_encoder_without_edge_index_across_the_gap(tmp_path):
    # the lines missing in the dropped block are estimated from the edge spacing in the scan, so
    # every block numbers the edges the same way: uneven blocks equal one block, also here
    st2, _ = make_store(tmp_path, dur=1.9, drops=DROPS, no_index=("enc_pinion",))
    a = derive_store(st2.path, write=False, block_s=1000.0)
    b = derive_store(st2.path, write=False, block_s=[0.11, 0.29, 0.053])
    assert any("no edge_index" in n for n in b.notes) and a.metrics["gaps"]["count"] == 1
    for k, v in a.signals.items():
        assert float(np.max(np.abs(b.signals[k] - v))) <= 1e-9 * float(np.max(np.abs(v))), k


def test_workers_two_equals_one(pair):
    st, _, _, many = pair
    two = derive_store(st.path, write=False, block_s=[0.11, 0.29, 0.053], workers=2)
    assert two.metrics["blocks"]["workers"] == 2
    for k, v in many.signals.items():
        np.testing.assert_array_equal(two.signals[k], v, err_msg=k)        # the same blocks: bit for bit
    assert two.metrics["signals"] == many.metrics["signals"]


@pytest.fixture(scope="module")
def halves(tmp_path_factory):
    """A record whose accelerometer amplitude doubles at 1.1 s (a load step)."""
    tmp = tmp_path_factory.mktemp("halves")
    st, m = make_store(tmp, dur=2.2, acc_scale=lambda t: np.where(t < 1.1, 1.0, 2.0))
    return st, m


def test_from_to_gives_each_half(halves):
    st, m = halves
    truth_h1 = (2 * np.pi * m.mesh_hz) ** 2 * m.amplitudes_m[0]          # |d²/dt² A sin(2π f_m t)|
    got = {}
    for lo, hi, gain in ((0.0, 1.08, 1.0), (1.12, None, 2.0)):
        r = derive_store(st.path, write=False, start_s=lo, stop_s=hi)
        assert r.metrics["time_range"]["from_s"] == lo
        t = r.signals["time_s"]
        assert t[0] >= lo and (hi is None or t[-1] <= hi)
        h1 = next(h["amplitude"] for h in r.metrics["signals"]["acc_loa_m_s2"]["harmonics"]
                  if h["harmonic"] == 1 and h["shaft"] == "")
        assert h1 == pytest.approx(gain * truth_h1, rel=0.01)
        got[gain] = h1
        # TE does not change with the accelerometer's gain: both halves see the same motion
        te = m.te(t)
        assert r.metrics["signals"]["te_m"]["rms"] == pytest.approx(float(np.std(te)), rel=0.02)
    assert got[2.0] / got[1.0] == pytest.approx(2.0, rel=0.01)


def test_from_to_errors_name_the_span(halves):
    st, _ = halves
    with pytest.raises(InputError, match=r"outside the record .*spans 0\.000\.\.2\.2"):
        derive_store(st.path, write=False, start_s=5.0)
    with pytest.raises(InputError, match="is not before"):
        derive_store(st.path, write=False, start_s=1.0, stop_s=0.5)


def test_cli_from_to_and_trends(halves, capsys):
    st, _ = halves
    code = main(["derive", str(st.path), "--from", "1.12", "--to", "2.1", "--workers", "1", "--json"])
    assert code == 0
    mj = json.loads(capsys.readouterr().out)
    assert mj["time_range"] == {"from_s": 1.12, "to_s": 2.1, "analysed_from_s": pytest.approx(1.12),
                                "analysed_to_s": pytest.approx(2.1)}
    man = json.loads((st.path / "manifest.json").read_text())
    assert man["derived"]["time_range"]["from_s"] == 1.12
    tr = pq.read_table(st.path / "trends.parquet").to_pandas()
    assert {"t_start_s", "t_end_s", "time_s", "pinion_speed_rpm", "gear_speed_rpm", "te_m_rms", "te_m_h1",
            "acc_loa_m_s2_rms", "acc_loa_m_s2_h1"} <= set(tr.columns)
    assert tr["t_start_s"].min() >= 1.12 and tr["t_end_s"].max() <= 2.1
    assert np.all(np.diff(tr["time_s"]) > 0)
    assert mj["trends"]["rows"] == len(tr)
    assert tr["pinion_speed_rpm"].to_numpy() == pytest.approx(1000.0, rel=1e-4)
    # derived.parquet is written in row groups with the grid's time in its statistics
    pf = pq.ParquetFile(st.path / "derived.parquet")
    assert pf.metadata.num_row_groups >= 1 and pf.schema_arrow.names[0] == "time_s"
    code = main(["derive", str(st.path), "--from", "9", "--workers", "1"])
    err = capsys.readouterr().err
    assert code == 2 and "spans 0.000..2.2" in err and "Traceback" not in err
    assert len([ln for ln in err.strip().splitlines() if ln.strip()]) <= 3


def test_trends_rows_follow_a_load_step(halves):
    # the trend of the accelerometer's mesh harmonic doubles at 1.1 s: what a run-in or a load
    # change looks like over a long record (Hann-weighted least-squares fit on the measured mesh phase)
    st, m = halves
    r = derive_store(st.path, write=False, trend_interval_s=0.25)
    rows = r.metrics["trends"]
    assert rows["interval_s"] == 0.25 and rows["rows"] >= 7
    col = rows["columns"]["acc_loa_m_s2_h1"]
    truth = (2 * np.pi * m.mesh_hz) ** 2 * m.amplitudes_m[0]
    assert col["first"] == pytest.approx(truth, rel=0.02)
    assert col["last"] == pytest.approx(2 * truth, rel=0.02)


# The child's own peak: VmHWM of its address space (reset by execve). NOT getrusage's ru_maxrss,
# which Linux carries over execve from the forked parent, so that inside pytest it starts at
# pytest's own RSS (larger after building the 32 s store: 8 s 360-545 MB, 32 s 490-727 MB, ratio
# 1.33-1.37 on main, while a fresh interpreter peaked at 360 vs 343 MB). Signals are never kept in
# memory (KEEP_SIGNALS_SAMPLES = 0): with the default 1 M grid samples the 8 s record (0.33 M)
# would hold its signals and the 32 s one (1.28 M) would not, which hides growth.
PEAK = r"""
import sys, json
import rigpipe.derive as D
D.KEEP_SIGNALS_SAMPLES = 0
D.derive_store(sys.argv[1], write=False, unsteady="bin", workers=1, block_s=0.5)
hwm = [ln for ln in open("/proc/self/status") if ln.startswith("VmHWM:")][0].split()[1]
print(json.dumps({{"rss_kb": int(hwm)}}))
"""


def _bench_store(tmp, seconds):
    """The bench layout (bench/bench_ingest.py's rig: two encoders on 40-tooth wheels, three
    accelerometers at 51.2 kHz) at a low edge count (1800 lines, 30 k edges/s per encoder)."""
    from rigpipe.io.base import RawChannel, ReadResult
    from rigpipe.rig import parse_rig
    from rigpipe.store import write_store

    sys.path.insert(0, os.path.join(HERE, "..", "bench"))
    from bench_ingest import RIG

    rig = parse_rig(RIG.replace("lines_per_rev = 18000", "lines_per_rev = 1800"), "rig.toml")
    w = 1000 * 2 * math.pi / 60
    n = int(seconds * 1800 * w / (2 * math.pi))
    chans = []
    origin = 1_700_000_000_123_456_789
    for k, shaft in enumerate(("pinion", "gear")):
        t = np.arange(n) * (2 * math.pi / 1800 / w)
        t += 2e-6 * np.sin(2 * math.pi * 666.7 * t + k)
        tick = np.floor(t * 40e6).astype(np.int64)
        chans.append(RawChannel(f"enc_{shaft}", "encoder_edges", origin + tick * 25,
                                {"tick": tick, "edge_index": np.arange(n, dtype=np.int64)}, "count",
                                {"lines_per_rev": 1800, "counter_clock_hz": 40e6, "shaft": shaft}))
    ns = int(seconds * 51200)
    rng = np.random.default_rng(1)
    tn = origin + np.round(np.arange(ns) / 51200 * 1e9).astype(np.int64)
    for i in range(3):
        v = (0.1 * np.sin(2 * math.pi * 666.7 * np.arange(ns) / 51200) + 0.01 * rng.standard_normal(ns))
        chans.append(RawChannel(f"acc{i}", "accelerometer", tn, {"value": v.astype(np.float32)}, "V",
                                {"nominal_rate_hz": 51200.0}))
    src = tmp / f"b{seconds}.bin"
    src.write_bytes(b"synthetic bench layout")
    return write_store(ReadResult(chans), rig, tmp / f"b{seconds}.rigpipe", src)


def test_peak_memory_does_not_grow_with_length(tmp_path):
    rss = {}
    for sec in (8, 32):
        st = _bench_store(tmp_path, sec)
        env = dict(os.environ, PYTHONPATH=os.pathsep.join([os.path.join(HERE, ".."), os.environ.get("PYTHONPATH", "")]))
        r = subprocess.run([sys.executable, "-c", PEAK.format(here=HERE), str(st.path)], capture_output=True,
                           text=True, env=env, timeout=600)
        assert r.returncode == 0, r.stderr[-2000:]
        rss[sec] = json.loads(r.stdout.strip().splitlines()[-1])["rss_kb"]
    # 4x the record: the whole-record derive grew 2.09x here (355 -> 741 MB, ru_maxrss by hand);
    # blocks of 0.5 s, 256 k-row Parquet batches, 1 MB Welch batches, nothing kept: 287 -> 336 MB
    # (1.17x; what the remaining 49 MB is was not traced). Bound: within 25 %.
    print("peak RSS kB", rss, "ratio", rss[32] / rss[8])
    assert rss[32] < 1.25 * rss[8], rss


def test_trend_harmonic_exact_on_a_partly_covered_first_interval(tmp_path):
    # --from off the interval lattice: the first 0.5 s interval holds only its last ~5 %, and the
    # axial probe reads a 50 µm stand-off with a 3 µm line at the mesh phase (z_p × pinion angle,
    # test_derive_store's generator). Truth: the generator's 3 µm, independent of derive. A Hann
    # projection 2|Σ w·x·e^{-iφ}|/Σw (no mean in the model) reads this row tens of % off, the
    # least-squares fit of mean + harmonics (rigpipe.signal.accumulate.Trends) exactly. 1 %: the
    # chain's anti-alias filter at the 783 Hz mesh line and the 1 mV-class noise of the fit.
    import pyarrow.parquet as pq

    st, _ = make_store(tmp_path, dur=1.6)
    r = derive_store(st.path, write=True, start_s=0.462, trend_interval_s=0.5)
    tr = pq.read_table(st.path / "trends.parquet").to_pandas()
    cover = (tr["t_end_s"][0] - tr["t_start_s"][0]) / 0.5
    assert 0.03 < cover < 0.08 and tr["t_end_s"][0] == pytest.approx(0.5, abs=1e-9), cover
    assert np.allclose(tr["t_end_s"][:-1].to_numpy(), tr["t_start_s"][1:].to_numpy(), atol=1e-9)  # rows meet
    h1 = tr["axial_displacement_m_h1"].to_numpy()
    assert h1[0] == pytest.approx(3e-6, rel=0.01), h1
    assert h1[1:] == pytest.approx(3e-6, rel=0.01), h1
    assert r.metrics["trends"]["rows"] == len(tr)
