"""`sim map --plot` and `sim optimise --plot` in the shared figure style, with units on every axis
(issue 16 §3): design parameters in the unit their name carries (µm, mm, °, N·m), objectives in
their display unit (LSTE in µm, stiffness per face width in N/(mm·µm), accelerations in m/s²).

The figures are taken at `rigpipe.viz.plotstyle.save` (every rigpipe PNG goes through it, atomic);
the expected numbers come from the command's own JSON output in SI, scaled here by hand.
"""
from __future__ import annotations

import json
import re

import numpy as np
import pytest

from rigpipe.cli.main import main
from rigpipe.cli.sim_map import OBJECTIVE_NAMES, objective_label
from rigpipe.dynamics.design_map import DYNAMIC, OBJECTIVES, PARAMETERS, RELATIVE
from rigpipe.viz import plotstyle

UNIT = re.compile(r"\(([^()]*(?:\([^()]*\))?[^()]*)\)$")   # the trailing "(unit)", N/(mm·µm) included


def _unit(label: str) -> str:
    m = UNIT.search(label)
    assert m, f"label without a unit: {label!r}"
    return m.group(1)


def test_every_parameter_and_objective_label_carries_its_unit():
    expect = {"_um": "µm", "_mm": "mm", "_deg": "°", "_Nm": "N·m", "_ratio": "–"}
    for name in PARAMETERS:
        for typed in (name, f"{name}.pinion"):
            lab = plotstyle.parameter_label(typed)
            suffix = next((s for s in expect if name.endswith(s)), None)
            assert _unit(lab) == (expect[suffix] if suffix else "–"), lab
            assert "_" not in lab.split(" (")[0], lab             # readable, not the typed name
    assert plotstyle.parameter_label("tip_relief_um.gear") == "tip relief, gear (µm)"
    shown = {"lste_pp": "µm", "lste_h2": "µm", "k_mean": "N/(mm·µm)", "rms_loa_acc": "m/s²", "rms_dte": "µm",
             "vef_pp": "N", "peak_line_load": "N/mm", "loa_rms_change": "%", "contact_loss_tau": "–"}
    for o in (*OBJECTIVES, *DYNAMIC, *RELATIVE):
        lab = objective_label(o)
        assert o in OBJECTIVE_NAMES and _unit(lab), lab
        if o in shown:
            assert _unit(lab) == shown[o], lab


@pytest.fixture
def figures(monkeypatch):
    """Every figure saved by plotstyle.save during the test: axes labels, colour-bar labels and
    colour limits, the style's rcParams at save time."""
    got = []
    real = plotstyle.save

    def spy(fig, path):
        import matplotlib

        axes = []
        for ax in fig.axes:
            axes.append({"x": ax.get_xlabel(), "y": ax.get_ylabel(),
                         "clim": [c.get_clim() for c in ax.collections if hasattr(c, "get_clim") and c.get_array() is not None]})
        got.append({"path": str(path), "axes": axes, "font": matplotlib.rcParams["font.size"]})
        return real(fig, path)

    monkeypatch.setattr(plotstyle, "save", spy)
    monkeypatch.setenv("COLUMNS", "80")
    return got


def test_map_plot_labels_and_display_units(tmp_path, capsys, figures):
    png, out = tmp_path / "m.png", tmp_path / "m.parquet"
    assert main(["sim", "map", "--model", "seed003_rig", "--vary", "tip_relief_um=0:23:2",
                 "--vary", "tip_relief_length_mm=2.7:8.1:2", "--objective", "k_mean", "--workers", "1",
                 "--out", str(out), "--plot", str(png)]) == 0
    capsys.readouterr()
    assert png.stat().st_size > 10_000 and not list(tmp_path.glob("*.tmp*"))
    (fig,) = figures
    assert fig["font"] == plotstyle.STYLE["font.size"]                          # saved in the shared style
    heat, bar = fig["axes"][0], fig["axes"][-1]
    assert heat["x"] == "tip relief length (mm)" and heat["y"] == "tip relief (µm)"
    assert bar["y"] == "mean mesh stiffness per face width (N/(mm·µm))"
    # colour limits = the JSON's SI stiffness (N/m) per face width b = 75 mm, in N/(mm·µm)
    k = np.array([r["k_mean_N_per_m"] for r in json.loads(out.with_suffix(".json").read_text())["rows"]])
    shown = k / 0.075 * 1e-9
    assert 5 < shown.min() < 30                                                 # ISO 6336 cγα range
    np.testing.assert_allclose(heat["clim"][0], (shown.min(), shown.max()), rtol=1e-12)


def test_harris_plot_has_torque_in_newton_metres(tmp_path, capsys, figures):
    png = tmp_path / "h.png"
    assert main(["sim", "map", "--model", "seed003_rig", "--vary", "crowning_um=0:9.7:2", "--vary",
                 "torque_Nm=700:2300:2", "--objective", "lste_pp", "--workers", "1", "--plot", str(png),
                 "--json"]) == 0
    doc = json.loads(capsys.readouterr().out)
    heat, harris = figures
    assert heat["axes"][0]["x"] == "pinion torque (N·m)" and heat["axes"][0]["y"] == "crowning (µm)"
    assert harris["path"].endswith("h_harris.png")
    assert harris["axes"][0]["x"] == "pinion torque (N·m)"
    assert harris["axes"][0]["y"] == "LSTE peak-to-peak (µm)"
    lste_um = np.array([r["lste_pp_m"] for r in doc["rows"]]) * 1e6
    assert 0.1 < lste_um.max() < 100                                            # µm, not m
    np.testing.assert_allclose(heat["axes"][0]["clim"][0], (lste_um.min(), lste_um.max()), rtol=1e-12)


def test_optimise_plots_labels(tmp_path, capsys, figures):
    grid = ["sim", "optimise", "--model", "seed003_rig", "--method", "grid", "--vary", "crowning_um=0:8.3:2",
            "--vary", "helix_slope_um=-3.1:4.4:2", "--objective", "lste_pp", "--workers", "1"]
    assert main(grid + ["--plot", str(tmp_path / "g.png")]) == 0
    front = ["sim", "optimise", "--model", "seed003_rig", "--method", "nsga2", "--vary", "tip_relief_um=0:40",
             "--vary", "tip_relief_length_mm=2.3:13.7", "--objective", "lste_pp", "--objective", "k_min",
             "--population", "4", "--generations", "1", "--workers", "1"]
    assert main(front + ["--plot", str(tmp_path / "f.png")]) == 0
    capsys.readouterr()
    g, f = figures
    assert g["axes"][0]["x"] == "helix slope (µm)" and g["axes"][0]["y"] == "crowning (µm)"
    assert g["axes"][-1]["y"] == "LSTE peak-to-peak (µm)"                       # the colour bar
    assert f["axes"][0]["x"] == "LSTE peak-to-peak (µm)"
    assert f["axes"][0]["y"] == "minimum mesh stiffness per face width (N/(mm·µm))"
    for fig in figures:
        for ax in fig["axes"]:
            for lab in (ax["x"], ax["y"]):
                if lab:
                    _unit(lab)
