"""Self-contained HTML report of a :class:`rigpipe.compare.table.Comparison`.

One file, no external resources: the figures are matplotlib PNGs embedded as
base64 ``data:`` URIs and the style sheet is inline, so the report can be mailed
or archived and still look the same in any browser.

Contents: summary and verdict, the effect of the change (seed 003's table form)
when a baseline was given, the measured-vs-simulated table, figures per quantity
(time series overlaid, amplitude spectra with the mesh harmonics), dominant peaks,
what could not be compared and why, the processing chain, the model card with its
sources, software versions and input hashes.
"""
from __future__ import annotations

import base64
import html
import io
import math
import os
from pathlib import Path
from typing import Iterable

import numpy as np

from rigpipe.fsutil import atomic_write_text
from rigpipe.viz.plotstyle import envelope
from rigpipe.compare.table import (Comparison, SignalPair, effects_table, fmt, quantity_label, rows_table,
                                   shown, verdict_summary)

_CSS = """
body{font-family:-apple-system,"Segoe UI",Roboto,"DejaVu Sans",Arial,sans-serif;margin:0;background:#f4f5f7;color:#1d2330}
main{max-width:1180px;margin:0 auto;padding:24px 28px 60px;background:#fff;min-height:100vh}
h1{font-size:1.55em;margin:0 0 4px} h2{font-size:1.2em;margin:32px 0 10px;border-bottom:2px solid #dfe3ea;padding-bottom:4px}
h3{font-size:1.02em;margin:20px 0 6px}
.sub{color:#5b6475;margin:0 0 18px}
table{border-collapse:collapse;width:100%;font-size:.84em;margin:6px 0 12px}
.wrap{overflow-x:auto}
th,td{border:1px solid #dfe3ea;padding:4px 7px;text-align:right;white-space:nowrap}
th{background:#eef1f6;text-align:center;white-space:normal} td:first-child,td:nth-child(2){text-align:left}
tr:nth-child(even) td{background:#fafbfc}
td.pass{color:#11703a;font-weight:600} td.fail{color:#b3261e;font-weight:700;background:#fdecea!important}
.cards{display:flex;gap:14px;flex-wrap:wrap;margin:10px 0}
.card{flex:1 1 180px;border:1px solid #dfe3ea;border-radius:8px;padding:10px 14px;background:#fbfcfe}
.card b{display:block;font-size:1.35em;margin-top:2px}
.ok b{color:#11703a} .bad b{color:#b3261e}
img{max-width:100%;height:auto;border:1px solid #eceef2;border-radius:4px;margin:4px 0 10px}
pre{background:#f6f8fa;border:1px solid #dfe3ea;padding:10px;font-size:.8em;overflow:auto;max-height:420px}
ul.warn li{color:#8a5a00} ul.fail li{color:#b3261e;font-weight:600}
p.verdict{padding:8px 12px;border-radius:6px;margin:8px 0} p.verdict.ok{background:#e7f5ec;color:#11703a}
p.verdict.bad{background:#fdecea;color:#b3261e} .kv td:first-child{font-weight:600;width:28%}
footer{color:#7a8190;font-size:.8em;margin-top:40px}
"""


#: Quantities tabulated but not plotted (components of axial_disp, shown in its figure's content).
NO_FIGURE = {"axial_short", "axial_long"}


def _esc(x) -> str:
    return html.escape(str(x))


def _table(head: list[str], cells: list[list[str]], cls: str = "") -> str:
    out = [f'<div class="wrap"><table class="{cls}"><thead><tr>' + "".join(f"<th>{_esc(h)}</th>" for h in head) + "</tr></thead><tbody>"]
    for row in cells:
        tds = []
        for c in row:
            k = ' class="pass"' if c == "pass" else (' class="fail"' if c == "FAIL" else "")
            tds.append(f"<td{k}>{_esc(c)}</td>")
        out.append("<tr>" + "".join(tds) + "</tr>")
    out.append("</tbody></table></div>")
    return "".join(out)


def _kv(items: Iterable[tuple[str, object]]) -> str:
    rows = "".join(f"<tr><td>{_esc(k)}</td><td style='text-align:left'>{_esc(v)}</td></tr>" for k, v in items)
    return f'<table class="kv"><tbody>{rows}</tbody></table>'


def _tolerance_rows(m: dict) -> list[list[str]]:
    """The card's tolerances as compare reads them (rigpipe.compare.table.parse_tolerances)."""
    from rigpipe.compare.table import metric_label, parse_tolerances
    from rigpipe.errors import InputError

    raw = m.get("tolerances") or {}
    try:
        tols, eff = parse_tolerances(raw, "card.tolerances")
    except InputError:            # a hand-made Comparison: show them as given
        return [[str(k), "", str(v), str(k)] for k, v in raw.items()]
    rows = [[quantity_label(q), metric_label(mt), t.describe(), f"{q}.{mt}"] for (q, mt), t in tols.items()]
    rows += [[quantity_label(k.split(".", 1)[0]), f"change of the {metric_label(k.split('.', 1)[1])}",
              f"±{pp:g} pp (measured − simulated change)", f"{k}_change"] for k, pp in eff.items()]
    return rows


def _png(fig, close: bool = True) -> str:
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=85)
    if close:
        import matplotlib.pyplot as plt

        plt.close(fig)
    return "data:image/png;base64," + base64.b64encode(buf.getvalue()).decode("ascii")


def _img(uri: str, alt: str) -> str:
    return f'<img alt="{_esc(alt)}" src="{uri}">'


#: The time plots: this many revolutions of the slower shaft, and a zoom on this many mesh periods.
N_REVOLUTIONS = 3.0
N_ZOOM_MESH_PERIODS = 5.0


def signal_figure():
    """The three-panel figure of :func:`figure_signal` (a few revolutions; a zoom on a few mesh
    periods; the spectrum), to reuse for every quantity."""
    import matplotlib

    matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt

    from matplotlib.ticker import MaxNLocator

    fig = plt.figure(figsize=(12.0, 5.2))
    gs = fig.add_gridspec(2, 2, width_ratios=[1.0, 1.1], height_ratios=[1, 1])
    ax_rev = fig.add_subplot(gs[0, :])
    ax_zoom = fig.add_subplot(gs[1, 0])
    ax_f = fig.add_subplot(gs[1, 1])
    for ax in (ax_rev, ax_zoom, ax_f):
        ax.xaxis.set_major_locator(MaxNLocator(8))
    for ax in (ax_rev, ax_zoom):
        ax.yaxis.set_major_locator(MaxNLocator(6))
    # fixed margins: tight_layout would cost one extra draw per figure
    fig.subplots_adjust(left=0.065, right=0.985, bottom=0.095, top=0.91, wspace=0.2, hspace=0.48)
    return fig


def _reset(fig) -> None:
    """Empty a :func:`signal_figure` for the next quantity, back to its fresh state (scales,
    locators, autoscaling); its axes and ticks are kept, which is what reuse saves."""
    fig.axes[2].set_yscale("linear")          # a fresh figure's spectrum axis (default locators)
    for ax in fig.axes:
        for art in list(ax.lines) + list(ax.patches):
            art.remove()
        if ax.get_legend() is not None:
            ax.get_legend().remove()
        ax.set_title("")
        ax.relim()
        ax.set_xlim(0.0, 1.0)         # a fresh axes' view, then autoscaling on again
        ax.set_ylim(0.0, 1.0)
        ax.autoscale(enable=True)


#: The revolutions panel draws at most 2 points per bucket (about 1.2 per pixel column at the
#: report's size): the dense record (140 mesh periods at 48 kHz) costs Agg ~1 s to stroke.
ENVELOPE_BUCKETS = 700


def display_scale(s: SignalPair) -> tuple[float, str, bool]:
    """(factor, unit, about the mean) of a quantity's plots: lengths in µm about their mean
    (TE, axial displacement: the fluctuation is what is compared), the rest as stored."""
    from rigpipe.compare.table import display

    k, u = display(1.0, s.unit)
    return k, u, s.unit == "m"


def figure_signal(s: SignalPair, n_mesh_periods: float = N_ZOOM_MESH_PERIODS, n_harmonics: int = 6, *,
                  n_revolutions: float = N_REVOLUTIONS, fig=None) -> str:
    """One quantity as a PNG URI: measured and simulated overlaid over ``n_revolutions`` of the
    slower shaft (the whole window when shorter) with the zoom region shaded; the zoom on
    ``n_mesh_periods``; the amplitude spectra with the mesh harmonics. Lengths in µm about
    their mean (the means in the legend).

    ``fig``: a :func:`signal_figure` to draw into (emptied first, left open); by default a new
    figure is made and closed. Reuse gives the same picture and skips building the axes and
    their ticks again (about a third of the report's time).
    """
    reuse = fig is not None
    if reuse:
        _reset(fig)
    else:
        fig = signal_figure()
    ax_rev, ax_zoom, ax_f = fig.axes
    k, unit, about_mean = display_scale(s)
    t = np.asarray(s.t, dtype=np.float64)
    meas = k * np.asarray(s.measured, dtype=np.float64)
    sim = k * np.asarray(s.simulated, dtype=np.float64)
    labels = ["measured", "simulated"]
    if about_mean and t.size:
        means = [float(np.nanmean(meas)) if np.isfinite(meas).any() else math.nan,
                 float(np.nanmean(sim)) if np.isfinite(sim).any() else math.nan]
        meas, sim = meas - means[0], sim - means[1]
        # a mean below a millionth of the fluctuation is rounding (TE has its mean removed by the chain)
        scale = max(float(np.nanmax(np.abs(meas))) if np.isfinite(meas).any() else 0.0,
                    float(np.nanmax(np.abs(sim))) if np.isfinite(sim).any() else 0.0)
        labels = [f"{lab} (mean {'0' if abs(mu) <= 1e-6 * scale else fmt(mu)} {unit})"
                  for lab, mu in zip(labels, means)]
    ylab = f"[{unit}] about its mean" if about_mean else f"[{unit}]"      # the quantity is the suptitle
    has_mesh = math.isfinite(s.mesh_frequency_hz) and s.mesh_frequency_hz > 0
    has_rev = math.isfinite(s.revolution_hz) and s.revolution_hz > 0
    if t.size:
        span = t[-1] - t[0]
        rev_span = min(span, n_revolutions / s.revolution_hz) if has_rev else span
        zoom_span = min(span, n_mesh_periods / s.mesh_frequency_hz) if has_mesh else min(span, 0.1 * span)
        for ax, width in ((ax_rev, rev_span), (ax_zoom, zoom_span)):
            sel = t <= t[0] + width
            for y, col, lab, alpha in ((meas, "#1f5fbf", labels[0], 1.0), (sim, "#d9480f", labels[1], .85)):
                tx, yx = envelope(t[sel], y[sel], ENVELOPE_BUCKETS) if ax is ax_rev else (t[sel], y[sel])
                ax.plot(1e3 * tx, yx, lw=0.9, color=col, alpha=alpha, label=lab)
        ax_rev.axvspan(1e3 * t[0], 1e3 * (t[0] + zoom_span), color="#f2c14e", alpha=0.25, lw=0)
        n_rev = rev_span * s.revolution_hz if has_rev else math.nan
        ax_rev.set_title(f"{fmt(n_rev, 3)} revolutions of the {s.revolution_shaft or 'slower shaft'} "
                         f"(shaded: the zoom below)" if has_rev else "the whole window", fontsize=9)
        ax_zoom.set_title(f"zoom: {fmt(zoom_span * s.mesh_frequency_hz, 3)} mesh periods" if has_mesh
                          else "zoom", fontsize=9)
    for ax in (ax_rev, ax_zoom):
        ax.set_xlabel("time in the analysis window [ms]")
        ax.set_ylabel(ylab, fontsize=8)
        ax.grid(alpha=.3)
    ax_rev.legend(loc="upper right", fontsize=8)
    f = np.asarray(s.freq)
    if f.size:
        fmax = (n_harmonics + 0.5) * s.mesh_frequency_hz if has_mesh else f[-1]
        if math.isfinite(s.band_hz) and s.band_hz > 0:
            fmax = min(fmax, 1.25 * s.band_hz)
        sel = f <= fmax
        am = k * np.asarray(s.amp_measured)[sel]
        as_ = k * np.asarray(s.amp_simulated)[sel]
        ax_f.plot(f[sel], am, lw=0.9, color="#1f5fbf", label="measured")
        ax_f.plot(f[sel], as_, lw=0.9, color="#d9480f", alpha=.85, label="simulated")
        if has_mesh:
            for j in range(1, int(fmax / s.mesh_frequency_hz) + 1):
                ax_f.axvline(j * s.mesh_frequency_hz, color="#888", lw=.6, ls=":")
        pos = np.concatenate([am, as_])
        pos = pos[np.isfinite(pos) & (pos > 0)]
        if pos.size:
            from matplotlib.ticker import FuncFormatter, LogLocator, NullLocator

            ax_f.set_yscale("log")
            ax_f.set_ylim(max(pos.max() * 1e-5, pos.min()), pos.max() * 2)
            ax_f.yaxis.set_major_locator(LogLocator(base=10.0, numticks=7))
            ax_f.yaxis.set_minor_locator(NullLocator())
            ax_f.yaxis.set_major_formatter(FuncFormatter(lambda v, _: f"{v:.0e}"))  # no mathtext: fast
    ax_f.set_xlabel("frequency [Hz]  (dotted: mesh harmonics)")
    ax_f.set_ylabel(f"amplitude [{unit}]", fontsize=8)
    ax_f.legend(loc="upper right", fontsize=8)
    ax_f.grid(alpha=.3)
    fig.suptitle(quantity_label(s.quantity), fontsize=10)
    return _png(fig, close=not reuse)


def figure_effect(c: Comparison, metric: str = "rms", max_panels: int = 4) -> str | None:
    """Grouped bars: before/after, measured and simulated (seed 003's comparison as a picture),
    for the first ``max_panels`` quantities in table order."""
    eff = [e for e in c.effects if e.metric == metric][:max_panels]
    if not eff:
        return None
    import matplotlib

    matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt

    from rigpipe.compare.table import display

    fig, axes = plt.subplots(1, len(eff), figsize=(3.0 * len(eff), 3.1), squeeze=False)
    for ax, e in zip(axes[0], eff):
        x = np.arange(2)
        mb, u = display(e.measured_before, e.unit)
        ma, _ = display(e.measured_after, e.unit)
        sb, _ = display(e.simulated_before, e.unit)
        sa, _ = display(e.simulated_after, e.unit)
        ax.bar(x - 0.18, [mb, sb], 0.36, color="#9bb7e0", label="baseline")
        ax.bar(x + 0.18, [ma, sa], 0.36, color="#1f5fbf", label="this recording")
        ax.set_xticks(x, [f"meas.\n{100 * e.measured_change:+.1f} %" if math.isfinite(e.measured_change) else "meas.",
                          f"sim.\n{100 * e.simulated_change:+.1f} %" if math.isfinite(e.simulated_change) else "sim."],
                      fontsize=8)
        ax.set_title(quantity_label(e.quantity), fontsize=9)
        ax.set_ylabel(f"RMS [{u}]", fontsize=8)
        ax.tick_params(axis="y", labelsize=8)
        ax.grid(axis="y", alpha=.3)
    axes[0][0].legend(fontsize=7, loc="upper left")
    fig.subplots_adjust(left=0.09, right=0.98, bottom=0.2, top=0.88, wspace=0.45)
    return _png(fig)


def _verdict_cards(c: Comparison) -> str:
    """The header: the verdict over every judged table (:func:`rigpipe.compare.table.compute_verdict`),
    its count per table, each failed row, and the operating point."""
    v = c.verdict
    op = c.operating_point
    cards = [
        ("pinion speed", f"{fmt(op.get('pinion_speed_rpm', math.nan))} rpm", ""),
        ("pinion torque", f"{fmt(op.get('pinion_torque_Nm', math.nan))} N·m", ""),
        ("judged rows within tolerance", f"{v['pass']} / {v['judged']}", "ok" if v["ok"] else "bad"),
    ]
    cards += [(t["title"], f"{t['pass']} / {t['pass'] + t['fail']}", "ok" if t["fail"] == 0 else "bad")
              for t in v["tables"].values() if t["pass"] + t["fail"]]
    cards.append(("not compared", str(len(c.not_compared)), "bad" if c.not_compared else "ok"))
    out = [f'<p class="verdict {"ok" if v["ok"] else "bad"}"><b>{_esc(verdict_summary(v))}</b>'
           f' — exit code {v["exit_code"]}</p>']
    if v["failed"]:
        out.append("<ul class='fail'>" + "".join(f"<li>{_esc(f)}</li>" for f in v["failed"]) + "</ul>")
    out.append('<div class="cards">' + "".join(
        f'<div class="card {k}">{_esc(a)}<b>{_esc(b)}</b></div>' for a, b, k in cards) + "</div>")
    return "".join(out)


def render_html(c: Comparison) -> str:
    """The report as one HTML string."""
    m = c.model
    parts = [
        "<!DOCTYPE html><html lang='en'><head><meta charset='utf-8'>",
        f"<title>rigpipe compare — {_esc(Path(c.recording).name)} vs {_esc(m.get('name', ''))}</title>",
        f"<style>{_CSS}</style></head><body><main>",
        f"<h1>Measurement vs model: {_esc(Path(c.recording).name)}</h1>",
        f"<p class='sub'>model card <b>{_esc(m.get('name', '?'))}</b> — {_esc(m.get('title', ''))}"
        + (f"; baseline {_esc(Path(c.baseline.recording).name)}" if c.baseline is not None else "") + "</p>",
        _verdict_cards(c),
    ]
    if c.warnings:
        parts.append("<ul class='warn'>" + "".join(f"<li>{_esc(w)}</li>" for w in c.warnings) + "</ul>")
    if c.effects:
        parts.append("<h2>Effect of the change (baseline → this recording)</h2>")
        parts.append("<p>Relative change of each metric from the baseline recording to this one, "
                     "measured and simulated with the same model card at each recording's own operating point "
                     "and rig description (the form of seed 003's table).</p>")
        parts.append(_table(*effects_table(c.effects)))
        uri = figure_effect(c)
        if uri:
            parts.append(_img(uri, "effect of the change"))
    parts.append("<h2>Measured vs simulated</h2>")
    parts.append("<p>Both sides went through the recording's stored processing chain (same rate, filters, "
                 "cutoffs, windows and spectral settings). Ratio = measured / simulated; relative difference = "
                 "(measured − simulated) / |simulated|.</p>")
    parts.append(_table(*rows_table(c.rows)))
    if getattr(c, "runup", None):           # a run-up: order cuts and resonances (rigpipe.viz.runup_plots)
        from rigpipe.viz.runup_plots import report_section

        parts.append(report_section(c))
    if c.baseline is not None:
        parts.append(f"<h3>Baseline: measured vs simulated ({_esc(Path(c.baseline.recording).name)})</h3>")
        parts.append("<p>The baseline recording against the same card at its own operating point; its judged "
                     "rows count in the verdict.</p>")
        judged = [r for r in c.baseline.rows if shown(r, ())]
        if judged:
            parts.append(_table(*rows_table(judged)))
        parts.append(f"<details><summary>all {len(c.baseline.rows)} rows of the baseline</summary>"
                     + _table(*rows_table(c.baseline.rows)) + "</details>")
    if c.noise:
        from rigpipe.compare.table import display

        parts.append("<h3>Measured noise floor</h3><p>Noise-equivalent RMS of each measured quantity "
                     "(empirical: the spectrum between the mesh harmonics; closed form: encoder edge timing, "
                     "docs/encoder-noise.md in the rigpipe repository) and the signal-to-noise ratio of its RMS.</p>")
        cells = []
        for q, nz in c.noise.items():
            nf = nz.get("noise_floor") or {}
            u = nz.get("unit", "")
            emp = display(nf["empirical"], u)[0] if nf.get("empirical") is not None else math.nan
            cf = display(nf["closed_form"], u)[0] if nf.get("closed_form") is not None else math.nan
            snr = nz.get("snr_db")
            cells.append([quantity_label(q), display(1.0, u)[1], fmt(emp), fmt(cf),
                          "—" if snr is None else f"{float(snr):.1f}"])
        parts.append(_table(["quantity", "unit", "empirical floor", "closed-form floor", "SNR [dB]"], cells))
    if c.not_compared:
        parts.append("<h3>Not compared</h3>")
        parts.append(_table(["what", "why"], [[w, y] for w, y in c.not_compared]))
    if c.signals:
        import matplotlib.pyplot as plt

        parts.append("<h2>Signals</h2>")
        fig = signal_figure()             # one figure for all quantities
        for q, s in c.signals.items():
            if q in NO_FIGURE:
                continue
            parts.append(f"<h3>{_esc(quantity_label(q))}</h3>")
            parts.append(_img(figure_signal(s, fig=fig), f"{q} time series and spectrum"))
            peaks = s.matched_peaks()
            if peaks:
                k, unit, _ = display_scale(s)
                tol = s.peak_match_hz
                parts.append(f"<p>Dominant peaks ({len(s.peaks_measured)} measured, {len(s.peaks_simulated)} "
                             f"simulated, the largest below the cut-off), paired when at most "
                             f"{fmt(tol)} Hz apart (two bins of the spectral resolution); a peak without a "
                             f"partner is listed alone.</p>")
                cells = []
                for pk in peaks:
                    f0 = pk.frequency
                    order = f"{f0 / s.mesh_frequency_hz:.3f} f_m" if math.isfinite(s.mesh_frequency_hz) \
                        and s.mesh_frequency_hz > 0 else "—"
                    if math.isfinite(s.revolution_hz) and s.revolution_hz > 0:
                        order += f", {f0 / s.revolution_hz:.2f} × {s.revolution_shaft or 'shaft'}"
                    cells.append([fmt(f0), pk.kind, fmt(pk.f_measured), fmt(k * pk.a_measured),
                                  fmt(pk.f_simulated), fmt(k * pk.a_simulated), order])
                parts.append(_table(["peak f [Hz]", "found in", "measured f [Hz]", f"measured amp. [{unit}]",
                                     "simulated f [Hz]", f"simulated amp. [{unit}]", "f / f_m, shaft order"],
                                    cells))
        plt.close(fig)
    from rigpipe.report.params import (chain_rows, cite, operating_point_rows, simulation_rows, validity_rows)

    parts.append("<h2>Operating point</h2>")
    parts.append(_kv(operating_point_rows(c.operating_point)))
    if c.simulation:
        parts.append("<h2>Simulation</h2>")
        parts.append(_kv(simulation_rows(c.simulation)))
        sm = c.simulation.get("sensor_models") or {}
        if sm:
            parts.append("<h3>Sensor models</h3><p>What each rig sensor sees of the simulation "
                         "(rigpipe.compare.sensors).</p>")
            parts.append(_table(["sensor", "taken from the simulation"], [[k, str(v)] for k, v in sm.items()]))
    parts.append("<h2>Processing chain</h2>")
    parts.append("<p>As stored in the recording's manifest; the simulated signals were put through the same "
                 "chain (comparison.json has every value at full precision).</p>")
    parts.append(_kv(chain_rows(c.processing_chain)))
    parts.append("<h2>Model card</h2>")
    parts.append(_kv([("name", m.get("name", "")), ("kind", m.get("kind", "")), ("title", m.get("title", "")),
                      ("gear pair used", m.get("pair_source", ""))]))
    if m.get("validity"):
        parts.append("<h3>Validity</h3>")
        parts.append(_kv(validity_rows(m["validity"])))
    tol_rows = _tolerance_rows(m)
    if tol_rows:
        parts.append("<h3>Tolerances</h3>")
        parts.append(_table(["quantity", "metric", "tolerance", "card key"], tol_rows))
    srcs = m.get("sources") or []
    if srcs:
        parts.append("<h3>Sources</h3><ul>" + "".join(f"<li>{_esc(cite(s))}</li>" for s in srcs) + "</ul>")
    psrc = m.get("parameter_sources") or {}
    if psrc:
        chosen = sum(1 for v in psrc.values() if str(v).lower().startswith("chosen"))
        parts.append(f"<details><summary>Parameter sources ({len(psrc)} parameters, {chosen} chosen where the "
                     f"source paper is silent)</summary>")
        parts.append(_table(["parameter", "source"], [[k, cite(v)] for k, v in psrc.items()]))
        parts.append("</details>")
    parts.append("<h2>Software and inputs</h2>")
    parts.append(_table(["package", "version"], [[k, v] for k, v in c.versions.items()]))
    parts.append(_table(["input", "SHA-256"], [[k, v] for k, v in c.inputs.items()]))
    parts.append("<footer>Written by rigpipe compare. Self-contained: figures are embedded PNGs.</footer>")
    parts.append("</main></body></html>")
    return "\n".join(parts)


def write_report(c: Comparison, path: str | os.PathLike) -> Path:
    """Write the report atomically (temporary file, then rename). Returns the path."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    text = render_html(c)
    return atomic_write_text(path, text)
