"""What the report says and how (issue 11 §8): units a reader expects, time plots over shaft
revolutions with a mesh-period zoom, peaks paired by frequency, parameter tables with units
and sensible digits, times from the recording start, citations inside the repository."""
from __future__ import annotations

import html as html_mod
import math
import re
from pathlib import Path

import numpy as np
import pytest

from rigpipe.compare.run import iso_utc, recording_times
from rigpipe.compare.table import SignalPair, match_peaks
from rigpipe.report.html import figure_signal, render_html, signal_figure
from rigpipe.report.params import cite, number

from test_compare_report import synthetic_comparison

ROOT = Path(__file__).resolve().parents[1]
EPOCH_NS = 1_700_000_000_000_000_000          # 2023-11-14T22:13:20Z, a realistic device clock


def _rows(html: str, after: str) -> list[list[str]]:
    """The body rows of the first table after the text ``after``, as cell texts."""
    part = html[html.index(after):]
    table = part[part.index("<tbody>"):part.index("</tbody>")]
    return [[html_mod.unescape(re.sub(r"<[^>]+>", "", c)) for c in re.findall(r"<td[^>]*>(.*?)</td>", tr)]
            for tr in re.findall(r"<tr>(.*?)</tr>", table)]


def test_match_peaks_pairs_by_frequency_only():
    # the defect: rank 1 measured (16.67 Hz, a once-per-rev line) sat beside rank 1 simulated (1567 Hz)
    meas = [(16.67, 2.0), (783.3, 4.1), (1566.7, 0.14)]
    sim = [(1566.7, 0.13), (783.3, 4.08), (2350.0, 0.04)]
    got = [(p.f_measured, p.f_simulated, p.kind) for p in match_peaks(meas, sim, tol_hz=3.33)]
    nan = math.nan
    want = [(16.67, nan, "measured only"), (783.3, 783.3, "both"), (1566.7, 1566.7, "both"),
            (nan, 2350.0, "simulated only")]
    assert len(got) == len(want)
    for g, w in zip(got, want):
        assert g[2] == w[2] and all((math.isnan(a) and math.isnan(b)) or a == b for a, b in zip(g[:2], w[:2]))
    # nearest first, each peak used once: 103 pairs with 102 (1 Hz), 100 stays alone
    got = match_peaks([(100.0, 1.0), (103.0, 1.0)], [(102.0, 1.0)], tol_hz=3.0)
    assert [(p.f_measured, p.kind) for p in got] == [(100.0, "measured only"), (103.0, "both")]
    # beyond the tolerance: two rows, never one
    assert [p.kind for p in match_peaks([(100.0, 1.0)], [(104.0, 1.0)], tol_hz=3.0)] == ["measured only",
                                                                                       "simulated only"]


def _te_pair(f_rev=13.1, z=47, fs=48_000.0, dur=0.7):
    """TE with a 2 µm mean, 1 µm at the mesh and 0.5 µm once per revolution (odd speed, not tuned)."""
    fm = z * f_rev
    t = np.arange(int(dur * fs)) / fs
    meas = 2e-6 + 1e-6 * np.sin(2 * np.pi * fm * t) + 0.5e-6 * np.sin(2 * np.pi * f_rev * t + 0.3)
    sim = 1e-6 * np.sin(2 * np.pi * fm * t + 0.1)
    f = np.fft.rfftfreq(t.size, 1 / fs)
    amp = 2 * np.abs(np.fft.rfft(meas - meas.mean())) / t.size
    amps = 2 * np.abs(np.fft.rfft(sim)) / t.size
    s = SignalPair("te", "m", t, meas, sim, f, amp, amps, fm, 3.5 * fm,
                   [(f_rev, 0.5e-6), (fm, 1e-6)], [(fm, 1e-6)], revolution_hz=f_rev, revolution_shaft="pinion",
                   peak_match_hz=2 * fs / t.size)
    return s, fm, f_rev


def test_time_plots_span_revolutions_and_zoom_in_micrometres_about_the_mean():
    import matplotlib.pyplot as plt

    s, fm, f_rev = _te_pair()
    fig = signal_figure()
    figure_signal(s, fig=fig)
    ax_rev, ax_zoom, ax_f = fig.axes
    dt_ms = 1e3 / 48_000.0
    # three revolutions of the pinion (229 ms at 13.1 Hz) and five mesh periods (0.81 ms), to a sample
    x_rev = ax_rev.lines[0].get_xdata()
    assert x_rev[-1] == pytest.approx(1e3 * 3 / f_rev, abs=dt_ms)
    assert ax_zoom.lines[0].get_xdata()[-1] == pytest.approx(1e3 * 5 / fm, abs=dt_ms)
    assert "3 revolutions of the pinion" in ax_rev.get_title() and "5 mesh periods" in ax_zoom.get_title()
    # µm about the mean: the truth is 1e6·x − 2 µm (the two sines average to < 0.02 µm over
    # 9 revolutions: 0.5 µm / (π · 9)), hence 0.05 µm
    y = ax_zoom.lines[0].get_ydata()
    truth = 1e6 * np.asarray(s.measured)[: y.size] - 2.0
    assert np.max(np.abs(y - truth)) < 0.05
    # the revolutions panel is min-max decimated for drawing: every extreme survives, to 0.05 µm
    n_rev = int(round(3 / f_rev * 48_000.0)) + 1
    y_rev = ax_rev.lines[0].get_ydata()
    assert y_rev.size < n_rev
    assert y_rev.max() == pytest.approx(1e6 * np.max(s.measured[:n_rev]) - 2.0, abs=0.05)
    assert y_rev.min() == pytest.approx(1e6 * np.min(s.measured[:n_rev]) - 2.0, abs=0.05)
    assert "µm" in ax_rev.get_ylabel() and "about its mean" in ax_rev.get_ylabel()
    assert ax_f.get_ylabel() == "amplitude [µm]"
    assert np.max(ax_f.lines[0].get_ydata()) == pytest.approx(1.0, rel=0.05)   # the 1 µm mesh line, in µm
    legend = [t.get_text() for t in ax_rev.get_legend().get_texts()]
    mean_shown = float(re.search(r"mean (\S+) µm", legend[0]).group(1))
    assert mean_shown == pytest.approx(2.0, abs=0.05)
    assert re.search(r"simulated \(mean 0 µm\)", legend[1]) or "e-" not in legend[1]
    plt.close(fig)


def test_peak_table_pairs_by_frequency_in_the_report():
    c = synthetic_comparison()
    s, fm, f_rev = _te_pair()
    c.signals = {"te": s}
    text = render_html(c)
    rows = _rows(text, "Dominant peaks")
    # measured: 13.1 Hz (once per rev) and f_m; simulated: f_m only -> 2 rows, never 13.1 beside f_m
    assert [r[1] for r in rows] == ["measured only", "both"]
    assert rows[0][4] == "—" and float(rows[0][2]) == pytest.approx(f_rev, rel=1e-3)
    assert float(rows[1][2]) == pytest.approx(fm, rel=1e-3) and float(rows[1][4]) == pytest.approx(fm, rel=1e-3)
    assert float(rows[1][3]) == pytest.approx(1.0) and float(rows[0][3]) == pytest.approx(0.5)   # µm
    assert "1.000 f_m, 47.00 × pinion" in rows[1][6]


def test_recording_times_relative_to_the_start():
    # 1.7e9 s after the epoch is 2023-11-14T22:13:20Z (date(1970,1,1) + 19675 days + 80000 s)
    assert iso_utc(EPOCH_NS + 5) == "2023-11-14T22:13:20.000000005Z"
    manifest = {"channels": {"a": {"t_start_ns": EPOCH_NS + 250_000_000}, "b": {"t_start_ns": EPOCH_NS + 5}}}
    # a store derived before issue 11: absolute epoch seconds (float64 resolves 2.4e-7 s there)
    got = recording_times(manifest, (1.7e9 + 0.0131, 1.7e9 + 0.7369))
    assert got["recording_start_ns"] == EPOCH_NS + 5
    assert got["window_from_start_s"] == pytest.approx([0.0131, 0.7369], abs=1e-6)
    # a store with time_origin_ns: the window is already relative to it
    manifest["time_origin_ns"] = EPOCH_NS
    got = recording_times(manifest, (0.0131, 0.7369))
    assert got["recording_start_utc"] == "2023-11-14T22:13:20.000000000Z"
    assert got["window_from_start_s"] == [0.0131, 0.7369]


def test_parameter_tables_have_units_and_sensible_digits():
    c = synthetic_comparison()
    c.operating_point = {"pinion_speed_rpm": 1000.0000542044894, "pinion_torque_Nm": 2139.7408655692443,
                         "window_s": [1700000000.0130672, 1700000000.7368798], "speed_spread": 6.608973417421156e-06,
                         "torque_source": "torque_gear × z_p/z_g", "oil_temperature_degC": 61.23456789,
                         **recording_times({"time_origin_ns": EPOCH_NS}, (0.0130672, 0.7368798))}
    c.processing_chain = {"rate_hz": 48000.0, "cutoff_hz": 2741.6668989410477, "resolution_hz": 1.6666666666666667,
                          "trim_s": 0.0130625, "max_speed_variation": 0.02, "method": "fir",
                          "shaft_hz": {"gear": 41.228073668286434, "pinion": 16.666668078668984}}
    c.simulation = {"duration_s": 0.7500201161204586, "sample_rate_hz": 74416.67070038409, "steady": True,
                    "sensor_models": {"acc_loa": "ÿ_p", "probe_axial": "z_p"}}
    text = render_html(c)
    op = dict(_rows(text, "<h2>Operating point</h2>"))
    assert op["recording start (device clock, UTC)"] == "2023-11-14T22:13:20.000000000Z"
    assert op["analysis window, from the recording start"] == "0.01307 – 0.7369 s (0.7238 s)"
    assert op["pinion speed (mean over the window)"] == "1000 rpm"
    assert op["pinion torque"] == "2139.7 N·m"
    assert op["speed spread (max − min) / mean"] == "0.000661 %"
    assert op["oil temperature"] == "61.23 °C"                 # an unknown key: shown, unit from its suffix
    chain = dict(_rows(text, "<h2>Processing chain</h2>"))
    assert chain["low-pass cut-off"] == "2741.7 Hz" and chain["spectral resolution"] == "1.667 Hz"
    assert chain["pinion rotation frequency"] == "16.6667 Hz" and chain["speed variation allowed (±)"] == "2 %"
    sim = dict(_rows(text, "<h2>Simulation</h2>"))
    assert sim["simulated duration (steady state)"] == "0.75 s" and sim["steady state reached"] == "yes"
    assert dict(_rows(text, "<h3>Sensor models</h3>"))["probe_axial"] == "z_p"
    assert dict(_rows(text, "<h3>Validity</h3>"))["pinion speed"] == "100 – 3000 rpm"
    # no raw dicts, no epoch seconds, no 10-digit floats anywhere outside the hashes
    body = re.sub(r"[0-9a-f]{64}|\d{4}-\d\d-\d\dT[\d:.]+Z", "", re.sub(r'src="data:[^"]+"', "", text))
    assert "1700000000" not in body and "{" not in re.sub(r"<style>.*?</style>", "", body, flags=re.S)
    assert not re.search(r"\d\.\d{7,}", body)


def test_number_and_cite():
    assert number(2741.6668989410477, 5) == "2741.7" and number(0.0130625, 4) == "0.01306"
    assert number(6.6e-9, 3) == "6.60e-09" and number(float("nan")) == "—"
    got = cite("seed 003 (003_1f1dca2820d84935.txt): gear table")
    assert got.startswith("seed 003 [“Numerical Analysis and Experimental Validation") and got.endswith(": gear table")
    assert "docs/references.md" in cite("seed 009 (009_0123456789abcdef.txt)")
    # a card citing the seed without its file (sims/*.toml since issue 11): the first mention is cited
    got2 = cite("seed 003: gear table; seed 003 again")
    assert got2.startswith("seed 003 [“Numerical Analysis") and got2.endswith("; seed 003 again")
    assert not re.search(r"_[0-9a-f]{16}\.txt", got)


def test_docs_cite_nothing_outside_the_repository():
    """README, docs/ and the compare/report code name no seed file and no path outside the
    repository; every docs/ file the README links to exists."""
    files = [ROOT / "README.md", *sorted((ROOT / "docs").rglob("*.md")), *sorted((ROOT / "docs").rglob("*.toml")),
             *sorted((ROOT / "rigpipe" / "compare").glob("*.py")), *sorted((ROOT / "rigpipe" / "report").glob("*.py")),
             ROOT / "rigpipe" / "viz" / "compare_rerun.py", ROOT / "rigpipe" / "cli" / "compare.py",
             ROOT / "scripts" / "demo.py"]
    bad = []
    for p in files:
        for i, line in enumerate(p.read_text(encoding="utf-8").splitlines(), 1):
            if re.search(r"\b\d{3}_[0-9a-f]{16}\.txt|shared/|/work/|\.\./shared", line):
                bad.append(f"{p.relative_to(ROOT)}:{i}: {line.strip()[:80]}")
    assert bad == []
    readme = (ROOT / "README.md").read_text(encoding="utf-8")
    for link in re.findall(r"\]\((docs/[^)#]+)", readme):
        assert (ROOT / link).exists(), link
    assert (ROOT / "docs" / "references.md").exists() and (ROOT / "docs" / "encoder-noise.md").exists()


def test_docs_state_the_bundled_recordings_duration():
    """The compare page's "0.75 s each" (the worked example of `make demo`, moved there from the
    README) is the bundled recordings' own duration (synth metadata)."""
    from mcap.reader import make_reader

    page = (ROOT / "docs" / "compare.md").read_text(encoding="utf-8")
    stated = re.search(r"40 MHz counter, ([\d.]+) s each", page)
    assert stated, "docs/compare.md no longer states the duration of the bundled recordings"
    for name in ("seed003_unmodified", "seed003_modified"):
        with open(ROOT / "recordings" / f"{name}.mcap", "rb") as fh:
            meta = {m.name: m.metadata for m in make_reader(fh).iter_metadata()}
        assert float(meta["rigpipe"]["duration_s"]) == float(stated.group(1)), name
