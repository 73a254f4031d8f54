"""``rigpipe campaign``: many recordings, one table.

Recordings are made by ``scripts/make_campaign.py`` (known motion on seed 003's pair: the TE's
mesh-order amplitudes are the truth; epoch device clocks 1.7e18 ns; speeds 730/1010/1290 rpm,
not tuned to anything). Tolerances:

- first mesh-order TE amplitude: 1.5 % — the flat-top amplitude spectrum's scalloping loss is
  < 0.01 dB, the rest is the 0.05 s records' few mesh periods next to the runout sidebands
  (measured: 0.3–0.9 % on these records);
- the effect's 95 % interval is checked against scipy's own Welch interval (an independent
  implementation, ``scipy.stats.ttest_ind(equal_var=False).confidence_interval``) to 1e-9.
"""
from __future__ import annotations

import importlib.util
import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from _foundation_util import ROOT, run_cli

spec = importlib.util.spec_from_file_location("make_campaign", ROOT / "scripts" / "make_campaign.py")
mc = importlib.util.module_from_spec(spec)
spec.loader.exec_module(mc)

SPEEDS = mc.SPEEDS_RPM
DUR = 0.05


@pytest.fixture(scope="module")
def camp(tmp_path_factory):
    """Two variants × three speeds × two repeats, run on 2 local workers."""
    from rigpipe.campaign import run

    d = tmp_path_factory.mktemp("camp")
    toml = mc.make_known(d, repeats=2, duration_s=DUR)
    res = run([toml], workers=2)
    return toml, res


def _rec(df):
    return df[df["row_kind"] == "recording"]


def test_two_variants_three_speeds_against_truth(camp):
    _, res = camp
    assert res.exit_code == 0 and [o.status for o in res.outcomes] == ["ok"] * 12
    df = _rec(res.table)
    assert len(df) == 12 and set(df["variant"]) == {"baseline", "relief"}
    for _, r in df.iterrows():
        truth = mc.repeat_amplitudes(r["variant"], int(r["repeat"]))[0]
        assert r["te_m_h1_amp"] == pytest.approx(truth, rel=0.015), r["recording"]
        assert r["measured_speed_rpm"] == pytest.approx(r["speed_rpm"], rel=1e-4)
        # torque channel: 2 N·m noise over 50 samples -> σ_mean 0.28 N·m; 2 N·m is 7 σ
        assert r["measured_torque_Nm"] == pytest.approx(mc.TORQUE_NM, abs=2.0)
        assert r["torque_source"] == "torque_pinion"
        assert r["te_m_snr_db"] > 20 and r["te_m_noise_floor"] > 0
        assert len(r["input_sha256"]) == 64 and r["chain_hash"] and Path(r["store"]).is_dir()
    for p in res.outputs.values():
        assert Path(p).is_file()
    html = Path(res.outputs["report"]).read_text()
    assert html.count("data:image/png;base64,") == 2            # trends against speed, effects
    assert ' src="http' not in html and "Welch" in html and "baseline" in html
    back = pd.read_parquet(res.outputs["parquet"])
    csv = pd.read_csv(res.outputs["csv"])
    assert len(back) == len(csv) == 12 and list(back.columns) == list(csv.columns)
    assert np.allclose(back["te_m_h1_amp"], csv["te_m_h1_amp"], rtol=1e-8)


def test_effect_with_repeats_matches_truth_and_scipy_welch(camp):
    from scipy import stats

    _, res = camp
    from rigpipe.campaign.report import effects

    eff = effects(res.table, "baseline")
    df = _rec(res.table)
    for rpm in SPEEDS:
        e = next(x for x in eff if x["metric"] == "te_m_h1_amp" and x["speed_rpm"] == rpm)
        truth = np.mean([mc.repeat_amplitudes("relief", r)[0] - mc.repeat_amplitudes("baseline", r)[0]
                         for r in range(2)])
        assert e["difference"] == pytest.approx(truth, rel=0.03)
        a = df[(df["variant"] == "relief") & (df["speed_rpm"] == rpm)]["te_m_h1_amp"].to_numpy()
        b = df[(df["variant"] == "baseline") & (df["speed_rpm"] == rpm)]["te_m_h1_amp"].to_numpy()
        ci = stats.ttest_ind(a, b, equal_var=False).confidence_interval(0.95)
        assert (e["ci95_low"], e["ci95_high"]) == pytest.approx((ci.low, ci.high), rel=1e-9)
        assert e["n_variant"] == e["n_baseline"] == 2 and e["uncertainty"] == "Welch t 95 %"
        assert e["ci95_low"] < truth < e["ci95_high"]


def test_single_run_per_condition_has_unknown_uncertainty(camp):
    from rigpipe.campaign.report import effects

    _, res = camp
    one = res.table[res.table["repeat"] == 0]
    eff = [e for e in effects(one, "baseline") if e["metric"] == "te_m_rms"]
    assert len(eff) == 3
    for e in eff:
        assert e["ci95_low"] is None and e["ci95_high"] is None and e["uncertainty"].startswith("unknown")
        assert e["relative"] < -0.15          # the relief lowers the TE RMS (truth: −21 %)


def test_up_to_date_campaign_is_skipped(camp, monkeypatch):
    from rigpipe.campaign import execute, run

    toml, res = camp
    before = {o.store: (Path(o.store) / "manifest.json").stat().st_mtime_ns for o in res.outcomes}
    monkeypatch.setattr(execute, "process_job", lambda job: pytest.fail(f"{job['input']} processed again"))
    again = run([toml], workers=2)
    assert [o.status for o in again.outcomes] == ["skipped"] * 12 and again.exit_code == 0
    assert not again.rewritten                       # table and report unchanged
    assert {o.store: (Path(o.store) / "manifest.json").stat().st_mtime_ns for o in again.outcomes} == before
    cols = [c for c in res.table.columns if c.endswith(("_rms", "_amp"))]
    pd.testing.assert_frame_equal(again.table[cols], res.table[cols])


def test_broken_recording_among_good_ones(tmp_path):
    good = [mc.write_known(tmp_path / f"g{i}.mcap", 1010.0, seed=i, duration_s=DUR) for i in range(2)]
    bad = tmp_path / "broken.mcap"
    data = good[0].read_bytes()
    bad.write_bytes(data[: len(data) // 3])           # cut mid-chunk (a copy interrupted)
    p = run_cli("campaign", str(good[0]), str(bad), str(good[1]), "--workers", "1", "--no-report", cwd=tmp_path)
    assert p.returncode == 2, p.stderr
    lines = [ln for ln in p.stderr.splitlines() if ln.strip()]
    assert len(lines) == 1 and lines[0].startswith(f"error: {bad}:") and "(input error, exit 2)" in lines[0]
    df = pd.read_parquet(tmp_path / "campaign.parquet")          # table in the current folder
    assert dict(zip(df["recording"].map(lambda s: Path(s).name), df["status"])) == {
        "g0.mcap": "ok", "broken.mcap": "failed", "g1.mcap": "ok"}
    assert (good[1].with_suffix(".rigpipe") / "metrics.json").is_file()


def test_internal_error_in_one_recording_is_exit_1(tmp_path, monkeypatch):
    from rigpipe import ingest_api
    from rigpipe.campaign import run

    recs = [mc.write_known(tmp_path / f"r{i}.mcap", 730.0, seed=i, duration_s=DUR) for i in range(2)]
    real = ingest_api.ingest

    def flaky(path, **kw):
        if Path(path).name == "r0.mcap":
            raise ZeroDivisionError("a bug")
        return real(path, **kw)

    monkeypatch.setattr(ingest_api, "ingest", flaky)
    res = run([str(r) for r in recs], workers=1, out=tmp_path / "o", report=False)
    assert res.exit_code == 1
    o0, o1 = res.outcomes
    assert o0.status == "failed" and o0.error_class == "internal error" and "ZeroDivisionError: a bug" in o0.error
    assert o1.status == "ok"


def test_same_stem_in_two_folders_gets_two_stores(tmp_path, monkeypatch):
    from rigpipe.campaign import run

    a = mc.write_known(tmp_path / "a" / "run.mcap", 1010.0, mc.VARIANTS["baseline"], duration_s=DUR, seed=1)
    b = mc.write_known(tmp_path / "b" / "run.mcap", 1010.0, mc.VARIANTS["relief"], duration_s=DUR, seed=2)
    res = run([str(a), str(b)], workers=1, out=tmp_path / "out", report=False)
    stores = [o.store for o in res.outcomes]
    assert res.exit_code == 0 and len(set(stores)) == 2
    assert all(Path(s).parent == tmp_path / "out" and Path(s).name.startswith("run-") for s in stores)
    df = _rec(res.table).set_index("recording")
    assert df.loc[str(a), "te_m_h1_amp"] == pytest.approx(3.0e-6, rel=0.015)
    assert df.loc[str(b), "te_m_h1_amp"] == pytest.approx(2.2e-6, rel=0.015)
    again = run([str(a), str(b)], workers=1, out=tmp_path / "out", report=False)   # a rerun finds them
    assert [o.status for o in again.outcomes] == ["skipped", "skipped"] and [o.store for o in again.outcomes] == stores
    # without --out: beside each input, which never collide (the table goes to the current folder)
    monkeypatch.chdir(tmp_path)
    res2 = run([str(a), str(b)], workers=1, report=False)
    assert [o.store for o in res2.outcomes] == [str(a.with_suffix(".rigpipe")), str(b.with_suffix(".rigpipe"))]


def test_kill_then_rerun_completes_the_rest(tmp_path):
    from rigpipe.campaign import run

    recs = [mc.write_known(tmp_path / f"k{i}.mcap", 1290.0, seed=i, duration_s=DUR) for i in range(3)]
    toml = tmp_path / "c.toml"
    toml.write_text("".join(f'[[recording]]\npath = "{r.name}"\nvariant = "v"\n' for r in recs))
    assert run([str(recs[0])], workers=1, out=tmp_path / "s", report=False).exit_code == 0
    env = {**os.environ, "RIGPIPE_TEST_KILL_AT": "rrd"}
    cmd = [sys.executable, "-c", "import sys; from rigpipe.cli.main import main; sys.exit(main())",
           "campaign", str(toml), "--workers", "1", "--out", str(tmp_path / "s"), "--quiet"]
    p = subprocess.run(cmd, env=env, capture_output=True, text=True, timeout=120, cwd=ROOT)
    assert p.returncode == -9                       # SIGKILL in the middle of k1's recording.rrd
    assert len(pd.read_parquet(tmp_path / "s" / "campaign.parquet")) == 1      # still the first run's table
    calls = []
    res = run([toml], workers=1, out=tmp_path / "s", status=lambda i, rec, what: calls.append((i, what)))
    assert res.exit_code == 0 and [o.status for o in res.outcomes] == ["skipped", "ok", "ok"]
    assert calls == [(0, "skipped"), (1, "done"), (2, "done"), (1, "ok"), (2, "ok")]   # as they happen
    df = pd.read_parquet(tmp_path / "s" / "campaign.parquet")
    assert len(df) == 3 and (df["status"] == "ok").all() and df["te_m_h1_amp"].notna().all()
    leftovers = [p.name for p in (tmp_path / "s").iterdir() if ".tmp-" in p.name]
    assert leftovers == []


def test_local_cluster_equals_local_run(tmp_path):
    from distributed import LocalCluster

    from rigpipe.campaign import run
    from rigpipe.executor import DaskExecutor

    recs = [mc.write_known(tmp_path / f"d{i}.mcap", rpm, seed=i, duration_s=DUR) for i, rpm in enumerate((730.0, 1290.0))]
    local = run([str(r) for r in recs], workers=2, out=tmp_path / "local", report=False)
    # worker threads in this process (no process start-up: seconds, not tens); the tasks still go through
    # the distributed scheduler, Client.map and as_completed like on a real cluster
    with LocalCluster(n_workers=2, threads_per_worker=1, processes=False, dashboard_address=None) as cl:
        ex = DaskExecutor(client=cl)
        try:
            dask = run([str(r) for r in recs], executor=ex, out=tmp_path / "dask", report=False)
        finally:
            ex.close()
    assert [o.status for o in dask.outcomes] == ["ok", "ok"]
    cols = [c for c in local.table.columns if c.endswith(("_rms", "_amp", "_freq", "_snr_db", "_noise_floor"))
            or c in ("measured_speed_rpm", "measured_torque_Nm", "input_sha256", "derive_hash", "chain_hash")]
    pd.testing.assert_frame_equal(local.table[cols], dask.table[cols], rtol=1e-12)


def test_cli_80_columns_piped(camp):
    toml, res = camp
    p = run_cli("campaign", str(toml), "--workers", "1")
    assert p.returncode == 0, p.stderr
    assert p.stderr == "" and "\x1b[" not in p.stdout              # no progress bar into a pipe
    lines = p.stdout.splitlines()
    assert max(len(ln) for ln in lines) <= 80
    assert "12 recordings, 0 processed, 12 up to date, 0 failed" in p.stdout
    for o in res.outcomes:                                        # names and numbers whole
        assert Path(o.input).name in p.stdout
    te = _rec(res.table)["te_m_rms"].iloc[0] * 1e6
    assert f"{te:.4g}" in p.stdout
    assert "RMS change against baseline" in p.stdout


def test_json(camp):
    toml, _ = camp
    p = run_cli("campaign", str(toml), "--workers", "1", "--json", "--baseline", "baseline")
    assert p.returncode == 0, p.stderr
    doc = json.loads(p.stdout)
    assert doc["exit_code"] == 0 and len(doc["recordings"]) == 12
    assert {r["variant"] for r in doc["recordings"]} == {"baseline", "relief"}
    assert all(Path(v).is_file() for v in doc["outputs"].values())
    e = next(x for x in doc["effects"] if x["metric"] == "te_m_h1_amp")
    assert e["relative"] == pytest.approx(-0.8 / 3.0, rel=0.05)


@pytest.mark.parametrize("entry, expect", [
    ('path = "x.mcap"\nspeed_rpm = -5', "recording[0] (x.mcap): speed_rpm: must be > 0 (got -5)"),
    ('path = "x.mcap"\nvariant = 3', "recording[0] (x.mcap): variant: must be a string (got 3)"),
    ('path = "nothing_*.mcap"', "recording[0] (nothing_*.mcap): path: the glob matches no file"),
    ('speed_rpm = 100', "recording[0].path: missing required key"),
    ('path = "x.mcap"\nnotes = [1, 2]', "recording[0] (x.mcap): notes: must be a string or number or boolean"),
])
def test_bad_campaign_entry_is_one_line(tmp_path, entry, expect):
    toml = tmp_path / "bad.toml"
    toml.write_text(f"[[recording]]\n{entry}\n")
    p = run_cli("campaign", str(toml))
    assert p.returncode == 2
    assert p.stderr.strip().splitlines() == [f"error: {toml}: {expect}"] or \
        (len(p.stderr.strip().splitlines()) == 1 and expect in p.stderr), p.stderr


def test_unknown_baseline_and_card_are_input_errors(camp):
    toml, _ = camp
    p = run_cli("campaign", str(toml), "--baseline", "basline")
    assert p.returncode == 2 and "--baseline basline: no such variant" in p.stderr and "baseline" in p.stderr
    p = run_cli("campaign", str(toml), "--model", "no_such_card")
    assert p.returncode == 2 and len(p.stderr.strip().splitlines()) == 1


def test_runup_speed_bins(tmp_path):
    """A kinematic 900 -> 1100 rpm ramp: rows per speed bin; each bin's TE RMS is the TE's
    (mesh-order amplitudes do not change with speed: sqrt(Σ A²/2) = 2.254 µm)."""
    from rigpipe.campaign import run

    rec = mc.write_ramp(tmp_path / "runup.mcap", 900.0, 1100.0, duration_s=0.15)
    res = run([str(rec)], workers=1, report=True, out=tmp_path / "out")
    df = res.table
    bins = df[df["row_kind"] == "speed_bin"]
    assert len(bins) >= 5 and (df["row_kind"] == "recording").sum() == 1
    truth = np.sqrt(sum(a * a for a in mc.VARIANTS["baseline"]) / 2)
    assert np.allclose(bins["te_m_rms"], truth, rtol=0.02)
    assert bins["speed_lo_rpm"].min() >= 895 and bins["speed_hi_rpm"].max() <= 1105
    assert (np.diff(bins["measured_speed_rpm"].to_numpy()) > 0).all()
    assert not bool(df[df["row_kind"] == "recording"]["stationary"].iloc[0])


def test_model_beside_the_measurement(tmp_path):
    """--model seed003_rig: both variants share the pair (the known motion changes only the TE), so
    the model's effect is ~0 while the measured one is the truth's −27 % of the first order."""
    from rigpipe.campaign import run
    from rigpipe.compare.run import compare_one
    from rigpipe.dynamics.cards import load_card
    from rigpipe.store import Store

    toml = mc.make_known(tmp_path, repeats=1, speeds=(1010.0,), duration_s=DUR)
    res = run([toml], workers=1, model="seed003_rig")
    assert res.exit_code == 0 and not res.model_errors
    df = _rec(res.table)
    st = df["store"].iloc[0]
    c = compare_one(Store.open(st), load_card("seed003_rig"))
    assert df["model_te_m_rms"].iloc[0] == pytest.approx(c.row("te", "rms").simulated, rel=1e-9)
    e = next(x for x in res.effects if x["metric"] == "te_m_h1_amp")
    assert e["relative"] == pytest.approx(-0.8 / 3.0, rel=0.05)
    assert abs(e["model_relative"]) < 0.01
    assert "(model)" in Path(res.outputs["report"]).read_text() or "model" in Path(res.outputs["report"]).read_text()


def test_progress_on_a_terminal_names_each_recording(camp, capsys, monkeypatch):
    """stderr a terminal (TTY_COMPATIBLE=1): the bar and one line per recording go there; stdout
    keeps only the results."""
    from rigpipe.cli.main import main

    toml, res = camp
    monkeypatch.setenv("TTY_COMPATIBLE", "1")
    capsys.readouterr()
    assert main(["campaign", str(toml), "--workers", "1"]) == 0
    import re

    cap = capsys.readouterr()
    err = re.sub(r"\x1b\[[0-9;?]*[A-Za-z]", "", cap.err)
    out = re.sub(r"\x1b\[[0-9;?]*[A-Za-z]", "", cap.out)
    for o in res.outcomes:
        assert f"up to date {Path(o.input).name}" in err
    assert "12/12" in err and "━" not in out and "12 up to date" in out
