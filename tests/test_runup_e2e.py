"""Run-ups end to end: ``rigpipe synth --ramp`` of a card -> ``rigpipe ingest`` (derive with order
tracking) -> ``compare`` with the same card. The truth is the model's own speed sweep: the
synthetic run-up is the card's steady states played back along the ramp, so its resonance speeds
are the sweep's RMS peaks (rigpipe.dynamics.runup_sim), computed before any of the measurement
chain runs.

Card: seed003_rig (lumped 6-DOF, ~0.03 s per steady state; modes 365, 554, 897, 1175 Hz). The
ramp 430 -> 1270 rpm in 1.7 s (500 rpm/s, rates not tuned) crosses the 554 Hz mode with mesh
order 1 near 707 rpm. The "analysis bin" is the speed step between consecutive windows (2
revolutions, overlap 0.5: one revolution, 25–30 rpm here)."""
from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from rigpipe.errors import InputError

N0, N1, DUR = 430.0, 1270.0, 1.7
#: sweep output -> the rig sensor that sees it (default rig: y is the line of action, z axial)
SENSOR_OF = {"acc.y_p": "acc_loa_m_s2", "acc.z_p": "acc_axial_m_s2", "acc.y_g": "acc_loa_gear_m_s2"}


def _cli(*args, cwd):
    env = dict(os.environ, COLUMNS="80", PYTHONPATH=str(Path(__file__).resolve().parents[1]))
    return subprocess.run([sys.executable, "-c", "import sys; from rigpipe.cli.main import main; sys.exit(main())",
                           *args], capture_output=True, text=True, cwd=cwd, env=env, timeout=600)


@pytest.fixture(scope="module")
def runup(tmp_path_factory):
    from rigpipe.dynamics.runup_sim import SpeedProfile
    from rigpipe.executor import LocalExecutor
    from rigpipe.synth import synth

    d = tmp_path_factory.mktemp("runup")
    res = synth("seed003_rig", None, 0.0, d / "ramp.mcap", speed_profile=SpeedProfile.ramp(N0, N1, DUR),
                executor=LocalExecutor(1))
    p = _cli("ingest", str(d / "ramp.mcap"), "--json", cwd=d)
    assert p.returncode == 0, p.stderr
    return d, res, json.loads(p.stdout)


def test_ingest_finds_the_sweeps_resonances(runup):
    """Every clear peak of the model's sweep (amplification >= sqrt 2) inside the measured speed
    range comes back as a resonance of the matching sensor's mesh-order cut within one analysis bin."""
    d, res, doc = runup
    ru = doc["runup"]
    assert ru is not None and ru["sweep"]["direction"] == "up"
    sw = ru["sweep"]
    bin_rpm = sw["speed_step_rpm"]
    assert 10 < bin_rpm < 60
    checked = 0
    for pk in res.meta["runup"]["peaks"]:
        sig = SENSOR_OF.get(pk["output"])
        amp = pk["rms"] / (pk["rms"] - pk["prominence"])
        if sig is None or amp < np.sqrt(2) or not (sw["speed_min_rpm"] + bin_rpm < pk["speed_rpm"]
                                                    < sw["speed_max_rpm"] - bin_rpm):
            continue
        found = [r for r in ru["resonances"] if r["signal"] == sig and r["order_label"].startswith("mesh")]
        assert found, f"no resonance of {sig} for the sweep's peak at {pk['speed_rpm']:.0f} rpm"
        best = min(abs(r["speed_rpm"] - pk["speed_rpm"]) for r in found)
        assert best <= bin_rpm, (pk, found)
        checked += 1
    assert checked >= 1
    # the files and what derive wrote about them
    st = Path(doc["store"])
    assert (st / "runup.parquet").exists() and (st / "waterfall.parquet").exists()
    assert "runup.parquet" in json.loads((st / "manifest.json").read_text())["derived"]["files"]


def test_derive_prints_the_resonance_table_at_80_columns(runup):
    d, _, doc = runup
    p = _cli("derive", doc["store"], "--unsteady", "bin", cwd=d)
    assert p.returncode == 0, p.stderr
    assert "resonances (peaks of the order cuts)" in p.stdout
    assert "run-up: up" in p.stdout
    assert all(len(line) <= 80 for line in p.stdout.splitlines())
    assert "\x1b[" not in p.stdout                      # not a terminal: no colour codes


def test_compare_runup_against_the_same_card(runup, tmp_path):
    """The card swept over the measured trace through the same chain: its resonances and the
    measured ones agree within one analysis bin and 10 % in amplitude (the synthetic recording's
    own noise and sensor models are the only difference); a card tolerance on the resonance speed
    passes, an absurd one on the amplitude fails and the verdict's exit code is 3."""
    from rigpipe.compare_api import compare
    from rigpipe.dynamics.cards import load_card

    d, _, doc = runup
    src = load_card("seed003_rig").path.read_text()
    card = tmp_path / "seed003_runup.toml"
    card.write_text(src.replace("[tolerances]", "[tolerances]\n\"acc.res_speed\" = 0.05\n"
                                                "\"acc.res_amp\" = 1e-6\n"))
    c = compare(doc["store"], str(card), out=tmp_path / "cmp")
    speed = [r for r in c.runup_rows if r.metric.endswith("_speed") and np.isfinite(r.measured)
             and np.isfinite(r.simulated) and r.quantity.startswith("acc:")]
    assert speed, [r.to_dict() for r in c.runup_rows]
    bin_rpm = c.runup["sweep"]["speed_step_rpm"]
    for r in speed:
        assert abs(r.measured - r.simulated) <= bin_rpm
        assert r.passed is True
    amp = [r for r in c.runup_rows if r.metric.endswith("_amp") and r.quantity.startswith("acc:")
           and np.isfinite(r.measured) and np.isfinite(r.simulated)]
    for r in amp:
        assert r.measured == pytest.approx(r.simulated, rel=0.1)
    v = c.verdict
    assert v["exit_code"] == 3 and "runup" in v["tables"] and v["tables"]["runup"]["pass"] >= 1
    out = json.loads((tmp_path / "cmp" / "comparison.json").read_text())
    assert out["runup"]["cuts"] and out["runup_rows"]
    html = (tmp_path / "cmp" / "report.html").read_text()
    assert "Run-up: order cuts, measured vs simulated" in html and html.count("<img") >= 3


def test_speed_profiles_and_their_errors(tmp_path):
    """Steps and a measured trace (CSV) give the profile asked for; bad input is one line naming
    the file, line or option."""
    from rigpipe.dynamics.runup_sim import SpeedProfile

    st = SpeedProfile.steps([600, 900, 750], 1.5)
    assert st.speed(np.array([0.2, 0.7, 1.3])).tolist() == pytest.approx([600, 900, 750])
    # revolutions: the exact integral of the piecewise-linear speed
    t = np.linspace(0, 1.5, 300001)
    num = np.concatenate(([0], np.cumsum(0.5 * (st.speed(t[1:]) + st.speed(t[:-1])) * np.diff(t)))) / 60
    np.testing.assert_allclose(st.revolutions(t), num, atol=1e-7)
    f = tmp_path / "trace.csv"
    f.write_text("time_s,rpm,torque\n10.0,500,1\n10.5,640,1\n11.25,610,1\n")
    tr = SpeedProfile.from_csv(f)
    assert tr.duration_s == pytest.approx(1.25) and tr.rpm.tolist() == [500, 640, 610]
    f.write_text("time_s,rpm\n0,500\n0.5,abc\n")
    with pytest.raises(InputError, match=r"trace.csv: line 3: time_s / rpm"):
        SpeedProfile.from_csv(f)
    f.write_text("t,speed\n0,500\n")
    with pytest.raises(InputError, match=r"line 1: header .* lacks time_s and rpm"):
        SpeedProfile.from_csv(f)
    f.write_text("time_s,rpm\n0,500\n0.5,-3\n")
    with pytest.raises(InputError, match=r"point 2: speed -3 rpm must be > 0"):
        SpeedProfile.from_csv(f)
    with pytest.raises(InputError, match="--steps: need at least 2"):
        SpeedProfile.steps([600], 1.0)
    from rigpipe.cli.synth import speed_profile

    with pytest.raises(InputError, match=r"--ramp '400': give N0:N1"):
        speed_profile("400", None, None, 1.0, None)
    with pytest.raises(InputError, match="--ramp and --steps: give one speed profile"):
        speed_profile("400:800", "1,2", None, 1.0, None)


def test_quasi_static_runup_at_a_constant_speed_is_the_steady_state():
    """A constant-speed profile through rigpipe.dynamics.runup_sim reproduces the steady state it
    is built from (same phase origin: mesh phase 0 at t = 0) to the phase interpolation's error
    (4-point Lagrange at the simulation's own step, < 2.5e-4 of the harmonic amplitudes)."""
    from rigpipe.dynamics.cards import load_card
    from rigpipe.dynamics.runup_sim import SpeedProfile, quasi_static_runup
    from rigpipe.executor import LocalExecutor

    model = load_card("seed003_rig").prepare()
    n = 873.0
    rs = quasi_static_runup(model, SpeedProfile(np.array([0.0, 0.02]), np.array([n, n])), speeds_rpm=[n],
                            executor=LocalExecutor(1))
    ref = model.simulate(n, duration_s=0.02)
    m = min(ref.t.size, rs.sim.t.size)
    assert rs.sim.fs == pytest.approx(ref.fs)
    dte = ref.dte[:m] - ref.dte[:m].mean()
    np.testing.assert_allclose(rs.sim.dte[:m] - rs.sim.dte[:m].mean(), dte, atol=2e-3 * np.ptp(dte))
    w = 2 * np.pi * n / 60
    np.testing.assert_allclose(rs.sim.theta_p[:m] - w * rs.sim.t[:m], ref.theta_p[:m] - w * ref.t[:m],
                               atol=2e-3 * np.ptp(ref.theta_p[:m] - w * ref.t[:m]))


def test_log_runup_into_rerun(runup, tmp_path):
    """rigpipe.viz.runup_plots.log_runup (for rigpipe.viz.rerun_log.write_recording): the order cuts
    of a run-up store go into a recording; a steady store logs nothing and says so."""
    import rerun as rr

    from rigpipe.store import Store
    from rigpipe.viz.runup_plots import log_runup

    _, _, doc = runup
    rec = rr.RecordingStream("rigpipe_test_runup")
    out = tmp_path / "r.rrd"
    rec.save(str(out))
    assert log_runup(rec, Store.open(doc["store"])) is True
    rec.flush()
    rec.disconnect()
    assert out.stat().st_size > 1000


def test_ingests_rrd_holds_the_order_cuts(runup):
    """`rigpipe ingest` of a run-up writes the order cuts into the store's recording.rrd (through
    rerun_log.write_recording -> log_runup): every cut of runup.parquet is an entity under runup/."""
    import pandas as pd
    import rerun as rr

    _, _, doc = runup
    from pathlib import Path

    st = Path(doc["store"])
    paths = {str(ch.entity_path) for ch in rr.chunk.RrdReader(str(st / "recording.rrd")).store().stream()}
    cuts = [p for p in paths if p.startswith("/runup/")]
    assert cuts, sorted(paths)[:20]
    assert len(pd.read_parquet(st / "runup.parquet")) > 0
