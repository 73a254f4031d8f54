"""compare() end to end: like with like (synth -> ingest -> compare), baseline effects, bad input.

The recordings are made here by the virtual rig (rigpipe.synth) from the bundled card
sims/seed003_rig.toml (seed 003, docs/references.md: 47/19 teeth, 1000 rpm,
865 N·m on the gear), so the "measurement" is the model itself seen through the
rig's sensors and the measurement chain. Whatever differs between the two sides of
the comparison is then what the measurement chain loses — which is what the tolerances
below state.
"""
from __future__ import annotations

import json
from pathlib import Path

import pytest

from rigpipe.cli.main import main as rigpipe_main
from rigpipe.compare.run import resolve_pair
from rigpipe.compare_api import compare
from rigpipe.dynamics.cards import load_card
from rigpipe.errors import InputError
from rigpipe.ingest_api import ingest
from rigpipe.rig import parse_rig
from rigpipe.synth import SynthOptions, default_rig_toml, synth

CARD = "seed003_rig"
MODIFICATION = """
[gear_pair.modification]
tip_relief_um = 12.0
tip_relief_length_mm = 1.6
crowning_um = 10.0
"""


def _rig_text(card, *, drop=(), modified=False) -> str:
    """The card's default virtual rig with a 1 GHz edge counter (so that edge-time
    quantisation, 1 ns x 105 rad/s x 0.134 m = 14 nm per edge, is far below the TE
    harmonics) and optionally without some sensors or with seed 003's modification
    (profile relief 12 µm over 1.6 mm, crowning 10 µm); plus a tangential accelerometer on
    the gear, which the 6-DOF card cannot model (it needs x_g)."""
    text = default_rig_toml(card).replace("counter_clock_hz = 40e6, counter_bits = 32",
                                          "counter_clock_hz = 1e9, counter_bits = 32")
    assert "counter_clock_hz = 1e9" in text
    head, *blocks = text.split("[[sensors]]")
    blocks = [b for b in blocks if not any(f'name = "{d}"' in b for d in drop)]
    if modified:
        head = head.replace("\n[operating_point]", MODIFICATION + "\n[operating_point]", 1)
        assert "[gear_pair.modification]" in head
    extra = ('[[sensors]]\nname = "acc_tangential"\nkind = "accelerometer"\nshaft = "gear"\n'
             'direction = "tangential"\ntopic = "/rig/acc/tangential"\ncalibration = { unit = "m/s^2" }\n\n')
    return head + "".join("[[sensors]]" + b for b in blocks) + "\n" + extra


# unmodelled="noise": the virtual rig records the tangential accelerometer (noise only) that
# the 6-DOF card cannot give, so that compare's listing of it is tested
QUIET = SynthOptions(graduation_error_arcsec=0.0, acc_noise_m_s2=0.0, probe_noise_V=0.0, torque_noise_Nm=0.0,
                     unmodelled="noise")


@pytest.fixture(scope="module")
def stores(tmp_path_factory):
    d = tmp_path_factory.mktemp("compare_run")
    card = load_card(CARD)
    out = {}
    for kind, kw in (("full", {}), ("modified", {"drop": ("probe_axial", "torque_gear"), "modified": True})):
        rig = parse_rig(_rig_text(card, **kw), f"{kind}.rig.toml")
        res = synth(card, rig, duration_s=1.0 if kind == "full" else 0.8, out_path=d / f"{kind}.mcap", options=QUIET)
        out[kind] = ingest(res.path, quiet=True)
    out["dir"] = d
    return out


def test_like_with_like(stores):
    c = compare(stores["full"].path, CARD, write=False)
    op = c.operating_point
    # the virtual rig ran the card at 1000 rpm; edge timing at 1 GHz over 0.6 s: < 1e-6
    assert op["pinion_speed_rpm"] == pytest.approx(1000.0, rel=1e-6)
    assert op["torque_source"].startswith("torque_gear")
    # torque channel without noise: 865 N·m on the gear x 47/19
    assert op["pinion_torque_Nm"] == pytest.approx(865.0 * 47 / 19, rel=1e-3)
    # the simulation covers the analysis window plus the chain's trimmed filter start-up
    win = op["window_s"][1] - op["window_s"][0]
    assert c.simulation["duration_s"] >= win + 2 * c.processing_chain["trim_s"]
    assert c.simulation["grid_rate_hz"] == c.processing_chain["rate_hz"]
    got = {(r.quantity, r.metric): r for r in c.rows}
    # Sampled sensors (accelerometers, probe): the chain's FIR passband ripple is 0.1 %
    # (60 dB), the cubic-spline resampling error < 1e-4, the virtual ADC's 4th-order
    # Butterworth at 20 kHz loses < 1e-6 at 2.35 kHz -> 0.5 %.
    for q in ("acc:acc_loa", "acc:acc_axial", "axial_disp"):
        for m in ("rms", "h1_amp", "h2_amp", "h3_amp", "kurtosis"):
            assert abs(got[(q, m)].rel_diff) < 5e-3, (q, m, got[(q, m)].rel_diff)
    # Encoders (TE, LOA acceleration): mesh harmonic 1 within 0.5 % (FIR ripple 0.1 %, edge
    # interpolation). The weaker harmonics 2 and 3 (2.7 % and 2.4 % of harmonic 1 in TE) carry
    # the edge-time quantisation, which is coherent with the mesh: 1 ns x 105 rad/s x 0.134 m =
    # 14 nm per edge, ~1 nm on a harmonic (measured 1.4 % and 3.5 % of them): 3 % and 8 %.
    # Broadband RMS: LOA within 3 % (its noise floor grows as f_co^2.5; encoder-noise note,
    # 3 harmonics: +-0.6 % for the chain alone), TE within 1 %.
    for q in ("te", "loa_acc"):
        assert abs(got[(q, "h1_amp")].rel_diff) < 5e-3
        assert abs(got[(q, "h2_amp")].rel_diff) < 3e-2
        assert abs(got[(q, "h3_amp")].rel_diff) < 8e-2
        for k in (1, 2, 3):      # same speed, same spectral grid: within a tenth of a bin
            assert got[(q, f"h{k}_freq")].measured == pytest.approx(got[(q, f"h{k}_freq")].simulated,
                                                                    abs=0.1 * c.processing_chain["resolution_hz"])
    assert abs(got[("te", "rms")].rel_diff) < 1e-2
    assert abs(got[("loa_acc", "rms")].rel_diff) < 3e-2
    # card tolerance loa_acc_rms = 3.0 (relative) -> a pass; dte_rms = 0.5 -> a pass
    assert got[("loa_acc", "rms")].passed is True and got[("te", "rms")].passed is True
    # the tangential accelerometer needs x_g, which the 6-DOF model lacks: listed, not dropped
    nc = dict(c.not_compared)
    assert "x_g" in nc["acc:acc_tangential"], nc
    # the dominant measured peak is the first mesh harmonic (the card's excitation)
    assert c.signals["loa_acc"].peaks_measured[0][0] == pytest.approx(47 * 1000 / 60, abs=2.0)


def test_effect_of_a_modification_measured_equals_simulated(stores):
    """A modified pair against the unmodified baseline: when the 'measurement' is the model,
    the measured change equals the simulated change (seed 003's table form)."""
    c = compare(stores["modified"].path, CARD, baseline=stores["full"].path, write=False)
    assert c.baseline is not None and c.effects
    eff = {(e.quantity, e.metric): e for e in c.effects}
    e = eff[("loa_acc", "h1_amp")]
    # both changes from the same pair of simulations through the same chain: 1 pp
    assert abs(e.difference_pp) < 1.0, e.to_dict()
    assert abs(eff[("acc:acc_loa", "rms")].difference_pp) < 1.0
    assert e.same_direction is True
    # modified recording has no probe and no torque channel: what can't be compared is listed,
    # and the torque comes from the rig description (865 N·m on the gear)
    nc = dict(c.not_compared)
    assert "axial_disp" in nc and "probe" in nc["axial_disp"]
    assert c.operating_point["torque_source"] == "rig description"
    # the virtual rig states 2139.74 N·m on the pinion (865 x 47/19 = 2139.737, rounded by the card)
    assert c.operating_point["pinion_torque_Nm"] == pytest.approx(865.0 * 47 / 19, rel=1e-5)
    # the model card's RMS-change tolerance (loa_acc_rms_change = 0.15) is applied
    assert eff[("loa_acc", "rms")].tolerance_pp == pytest.approx(15.0)


def _card_variant(tmp_path, old: str, new: str) -> Path:
    """The bundled card with one line changed, written to tmp_path."""
    text = Path(load_card(CARD).path).read_text()
    assert old in text
    cp = tmp_path / "card_variant.toml"
    cp.write_text(text.replace(old, new))
    return cp


def test_cli_writes_json_report_and_rrd(stores, tmp_path, capsys):
    cp = _card_variant(tmp_path, "pinion_speed_rpm = [100.0, 6000.0]", "pinion_speed_rpm = [2000.0, 6000.0]")
    out = tmp_path / "out"
    rc = rigpipe_main(["compare", str(stores["full"].path), "--model", str(cp), "--out", str(out), "--json"])
    assert rc == 0
    d = json.loads(capsys.readouterr().out)           # one JSON object on stdout
    assert any("outside the validity" in w and "pinion_speed_rpm" in w for w in d["warnings"])
    assert {r["quantity"] for r in d["rows"]} >= {"loa_acc", "te", "axial_disp"}
    for f in ("comparison.json", "report.html", "compare.rrd"):
        assert (out / f).stat().st_size > 0
    assert json.loads((out / "comparison.json").read_text())["rows"] == d["rows"]
    html = (out / "report.html").read_text()
    assert "seed 003 [“Numerical Analysis and Experimental Validation" in html and d["inputs"][str(cp)] in html
    assert not list(out.glob(".*tmp*"))


def test_bad_input(stores, tmp_path, capsys):
    st = stores["full"].path
    # unknown card: exit 2, one line, the bundled cards listed
    assert rigpipe_main(["compare", str(st), "--model", "no_such_card"]) == 2
    err = capsys.readouterr().err.strip()
    assert "\n" not in err and "seed003_rig" in err
    # a card pinning another gear pair: refused unless --use-card-pair
    text = Path(load_card(CARD).path).read_text().replace("teeth = [47, 19]", "teeth = [48, 19]")
    cp = tmp_path / "other_pair.toml"
    cp.write_text(text)
    assert rigpipe_main(["compare", str(st), "--model", str(cp), "--quiet"]) == 2
    err = capsys.readouterr().err
    assert "--use-card-pair" in err and "teeth" in err
    card = load_card(cp)
    rig = stores["full"].rig
    spec, why = resolve_pair(card, rig, use_card_pair=True)
    assert spec.teeth == (48, 19) and why.startswith("card")
    spec, why = resolve_pair(load_card(CARD), rig, use_card_pair=False)
    assert spec is rig.gear_pair                          # same geometry: the recording's pair
    # not a recording or store
    with pytest.raises(InputError, match="no such recording or store"):
        compare(tmp_path / "nothing.mcap", CARD, write=False)
    # a store whose derive found the speed unsteady (a run-up derived speed-binned): refused,
    # pointing to the speed-binned view
    import shutil

    runup = tmp_path / "runup.rigpipe"
    shutil.copytree(st, runup)
    m = json.loads((runup / "metrics.json").read_text())
    m["stationary"] = False
    m["speed"] = {"variation": 0.08, "min_rpm": 920.0, "max_rpm": 1080.0}
    (runup / "metrics.json").write_text(json.dumps(m))
    with pytest.raises(InputError, match="too unsteady.*speed-binned"):
        compare(runup, CARD, write=False)


def test_fe_card_like_with_like(tmp_path):
    """The FE model of seed 000 through the same path: its SimResult
    (theta_p/theta_g, node translations x/y/z of both gears) feeds the same sensor models.
    Realistic virtual rig (40 MHz counter, 3" graduation error, accelerometer noise 0.05 m/s²):
    mesh harmonic 1 of TE and LOA acceleration within 1 % (a narrow-bin amplitude, far above the
    noise; measured 0.0 %), accelerometer RMS within 1 % (their noise is 0.05 m/s² on > 5 m/s²)."""
    card = load_card("seed000_fe")
    res = synth(card, None, duration_s=1.0, out_path=tmp_path / "fe.mcap")
    c = compare(res.path, card, write=False)
    got = {(r.quantity, r.metric): r for r in c.rows}
    assert c.simulation["model_type"] == card.model_type
    for q in ("te", "loa_acc"):
        assert abs(got[(q, "h1_amp")].rel_diff) < 1e-2, (q, got[(q, "h1_amp")].rel_diff)
    accs = [q for (q, m) in got if q.startswith("acc:") and m == "rms"]
    assert accs
    for q in accs:
        assert abs(got[(q, "rms")].rel_diff) < 1e-2, (q, got[(q, "rms")].rel_diff)


def test_double_helical_card_probe_sees_the_floating_pinion(tmp_path):
    """Seed 004: the eddy-current probe sees the floating pinion's
    axial motion z_p. Through the realistic virtual rig, its RMS agrees within 1 % (probe noise
    1 mV on a µm-scale signal; measured 0.0 %), and mesh harmonic 1 of TE and LOA acceleration
    within 1 %. The card's bare 'axial_displacement = 0.5' is an RMS tolerance.

    TE mesh harmonic 1 is only ~0.031 µm here, and the virtual rig's encoders carry the random
    part of their graduation error (0.1 × 3" = 1.45e-6 rad per line, 18,000 lines), which the chain
    cannot correct in a 1 s record (9.5 pinion revolutions < the 20 the correction needs). i.i.d.
    line errors put an RMS amplitude of 2σ/√N = 2.17e-8 rad into every shaft order, i.e.
    2.17e-8 × (r_bp, r_bg) = (1.43, 2.86) nm of TE at the mesh order: 3.2 nm RMS together, 10 % of
    the harmonic. The bound is three times that (computed below from the card's geometry), plus
    1 % for the chain (measured: TE 5.1 %, LOA 4.9 %; 0.1 % before issue 11 §1 was a chance cancellation with
    the 238 ns float-epoch time noise)."""
    import math

    from rigpipe.derive import base_radii

    card = load_card("seed004_double_helical")
    res = synth(card, None, duration_s=1.0, out_path=tmp_path / "dh.mcap")
    c = compare(res.path, card, write=False)
    got = {(r.quantity, r.metric): r for r in c.rows}
    assert "z_p" in c.simulation["sensor_models"].values()          # the probe model
    assert abs(got[("axial_disp", "rms")].rel_diff) < 1e-2
    assert got[("axial_disp", "rms")].passed is True
    rbp, rbg = base_radii(card.gear_pair)
    sigma = 0.1 * 3.0 * math.pi / (180 * 3600)
    per_order = 2 * sigma / math.sqrt(18000)
    bound = 3 * per_order * math.hypot(rbp, rbg) / got[("te", "h1_amp")].simulated + 1e-2
    # LOA acceleration is the same angle signal twice differentiated: at one frequency its
    # relative error is TE's (measured 4.9 %)
    for q in ("te", "loa_acc"):
        assert abs(got[(q, "h1_amp")].rel_diff) < bound, (q, got[(q, "h1_amp")].rel_diff, bound)


def test_cli_exit_3_when_only_an_effect_tolerance_fails(stores, tmp_path, capsys, monkeypatch):
    """Issue 11 §3 end to end: every row of the first table passes (the 'measurement' is the
    model), the card's RMS-change tolerance is made 1e-5 pp, which no real pair of changes meets
    (they differ by the chain's noise, ~0.1 pp): the verdict fails on the effect table, exit 3,
    with every output written. At 80 columns with stdout not a terminal."""
    cp = _card_variant(tmp_path, "loa_acc_rms_change = 0.15", "loa_acc_rms_change = 1e-7")
    out = tmp_path / "out"
    monkeypatch.setenv("COLUMNS", "80")
    rc = rigpipe_main(["compare", str(stores["modified"].path), "--model", str(cp), "--out", str(out),
                       "--baseline", str(stores["full"].path)])
    cap = capsys.readouterr()
    assert rc == 3, cap.err
    d = json.loads((out / "comparison.json").read_text())
    assert (out / "report.html").stat().st_size > 0 and (out / "compare.rrd").stat().st_size > 0
    v = d["verdict"]
    assert v["tables"]["metrics"]["fail"] == 0 and v["tables"]["metrics"]["pass"] >= 2
    assert v["tables"]["effects"]["fail"] == 1 and v["fail"] == 1 and v["exit_code"] == 3
    e = [x for x in d["effects"] if x["quantity"] == "loa_acc" and x["metric"] == "rms"][0]
    assert e["passed"] is False and abs(e["difference_pp"]) > 1e-5
    assert "FAIL: 1 of" in " ".join(cap.out.split())
