"""Run-up figures and Rerun entities: the Campbell diagram (waterfall) and the order cuts.

- :func:`figure_campbell`: frequency against speed, colour = order-spectrum amplitude in dB
  re the largest, the tracked mesh orders as lines f = o·n/60, a model's natural frequencies as
  horizontal lines;
- :func:`figure_order_cuts`: amplitude of each order against speed, measured (solid) and, when
  given, simulated (dashed), the resonances marked;
- :func:`log_runup`: the order cuts into a Rerun recording on a ``speed_rpm`` timeline (a plot
  of amplitude against speed), ``runup/<signal>/<order>``;
- :func:`report_section`: the HTML section of ``rigpipe compare`` for a run-up.

The matplotlib figures use the shared style (:mod:`rigpipe.viz.plotstyle`).
"""
from __future__ import annotations

import html

import numpy as np

from rigpipe.viz import plotstyle as ps

DB_RANGE = 60.0
#: frequency rows of the Campbell image
FREQ_BINS = 400


def _unit(signal: str) -> str:
    return ps.column_unit(signal) or ""


def figure_campbell(waterfall, signal: str, orders: dict[str, float], *, natural_hz=None, max_hz: float | None = None,
                    ax=None):
    """Campbell diagram of one signal from a ``waterfall.parquet`` frame (rigpipe.runup)."""
    plt = ps.pyplot()
    g = waterfall[waterfall["signal"] == signal]
    own = ax is None
    if own:
        fig, ax = plt.subplots(figsize=(8.0, 4.2))
    else:
        fig = ax.figure
    if g.empty:
        ax.text(0.5, 0.5, f"no waterfall for {signal}", ha="center", transform=ax.transAxes)
        return fig
    w = g["window"].to_numpy()
    wins = np.unique(w)
    nb = int(np.count_nonzero(w == wins[0]))
    sp = g["speed_rpm"].to_numpy().reshape(wins.size, nb)[:, 0]
    f = g["frequency_hz"].to_numpy().reshape(wins.size, nb)
    a = g["amplitude"].to_numpy().astype(np.float64).reshape(wins.size, nb)
    ref = float(np.nanmax(a)) if np.isfinite(a).any() and np.nanmax(a) > 0 else 1.0
    db = 20 * np.log10(np.maximum(a, ref * 10 ** (-DB_RANGE / 20)) / ref)
    srt = np.argsort(sp)
    # each window's spectrum on a common frequency axis (its bins are orders: f = o·n/60), one
    # column per window between the midpoints of its neighbours' speeds
    top = max_hz or float(np.nanmax(f))
    fa = np.linspace(0.0, top, FREQ_BINS + 1)
    fc = 0.5 * (fa[1:] + fa[:-1])
    img = np.stack([np.interp(fc, f[i], db[i], right=np.nan) for i in srt], axis=1)
    s_sorted = sp[srt]
    mid = 0.5 * (s_sorted[1:] + s_sorted[:-1])
    if mid.size:
        edges = np.concatenate(([2 * s_sorted[0] - mid[0]], mid, [2 * s_sorted[-1] - mid[-1]]))
    else:
        edges = np.array([s_sorted[0] - 1.0, s_sorted[0] + 1.0])
    m = ax.pcolormesh(edges, fa, img, cmap="viridis", vmin=-DB_RANGE, vmax=0, shading="flat")
    fig.colorbar(m, ax=ax, label=f"dB re {ref:.3g} {_unit(signal)}")
    n = np.array([sp.min(), sp.max()])
    for lb, o in orders.items():
        if lb.startswith("mesh"):
            ax.plot(n, o * n / 60.0, color="w", lw=0.6, ls="--", alpha=0.7)
            ax.annotate(lb, (n[-1], min(o * n[-1] / 60.0, top)), color="k", fontsize=7, ha="right", va="bottom")
    for fn in natural_hz or ():
        if fn <= top:
            ax.axhline(fn, color="tab:red", lw=0.7, ls=":")
            ax.annotate(f"{fn:.0f} Hz", (n[0], fn), color="tab:red", fontsize=7, va="bottom")
    ax.set_ylim(0, top)
    ax.set_xlabel("pinion speed (rpm)")
    ax.set_ylabel("frequency (Hz)")
    ax.set_title(f"Campbell diagram: {ps.quantity_name(signal)}")
    return fig


def figure_order_cuts(cuts, signal: str, labels, *, sim_cuts=None, resonances=None, ax=None):
    """Order cuts of one signal (``runup.parquet`` frames): measured solid, simulated dashed."""
    plt = ps.pyplot()
    own = ax is None
    if own:
        fig, ax = plt.subplots(figsize=(8.0, 3.6))
    else:
        fig = ax.figure
    k, shown = ps.display_unit(_unit(signal))
    colours = plt.rcParams["axes.prop_cycle"].by_key().get("color", ["C0", "C1", "C2", "C3"])
    for i, lb in enumerate(labels):
        c = colours[i % len(colours)]
        for frame, ls, side in ((cuts, "-", "measured"), (sim_cuts, "--", "simulated")):
            if frame is None:
                continue
            g = frame[(frame["signal"] == signal) & (frame["order_label"] == lb)].sort_values("speed_rpm")
            if g.empty:
                continue
            ax.plot(g["speed_rpm"], k * g["amplitude"], ls=ls, color=c, lw=1.2,
                    label=f"{lb} {side}" if sim_cuts is not None else lb)
    for r in resonances or ():
        if r.get("signal") == signal and r.get("order_label") in labels:
            ax.plot([r["speed_rpm"]], [k * r["amplitude"]], "v", color="k", ms=5)
    ax.set_xlabel("pinion speed (rpm)")
    ax.set_ylabel(ps.label(ps.quantity_name(signal), shown))
    ax.set_title(f"Order cuts: {ps.quantity_name(signal)}")
    ax.legend(fontsize=7, ncol=2)
    return fig


def log_runup(rec, store) -> bool:
    """Log a derived store's order cuts into ``rec`` (Rerun): one scalar series per signal and
    order, ``runup/<signal>/<order label>``, on a sequence timeline ``speed_rpm`` (the window's
    mean speed, rounded to the rpm) and the ``time`` timeline (the window's centre). Returns
    False when the store holds no run-up. Called by :func:`rigpipe.viz.rerun_log.write_recording`."""
    import rerun as rr

    from rigpipe.runup import load

    m, cuts, _ = load(store)
    if cuts is None:
        return False
    _send_cuts(rec, "runup", cuts, with_time=True)
    rows = (m or {}).get("resonances") or []
    if rows:
        from rigpipe.runup import RESONANCE_COLUMNS, resonance_rows

        md = "| " + " | ".join(RESONANCE_COLUMNS) + " |\n|" + "---|" * len(RESONANCE_COLUMNS) + "\n"
        md += "\n".join("| " + " | ".join(c.replace("|", "/") for c in r) + " |" for r in resonance_rows(m))
        rr.log("docs/runup", rr.TextDocument("# Run-up resonances\n\n" + md, media_type=rr.MediaType.MARKDOWN),
               static=True, recording=rec)
    return True


def _send_cuts(rec, prefix: str, cuts, *, with_time: bool = False) -> None:
    """One scalar series per signal and order, ``<prefix>/<signal>/<order>``, on the ``speed_rpm``
    sequence timeline (and with ``with_time`` the ``time`` timeline, the window's centre)."""
    import rerun as rr

    for (sig, lb), g in cuts.groupby(["signal", "order_label"], observed=True, sort=False):
        g = g.sort_values("time_s" if with_time else "speed_rpm")
        y = g["amplitude"].to_numpy(dtype=np.float64)
        ok = np.isfinite(y)
        if not ok.any():
            continue
        idx = [rr.TimeColumn("speed_rpm", sequence=np.rint(g["speed_rpm"].to_numpy()[ok]).astype(np.int64))]
        if with_time:
            idx.append(rr.TimeColumn("time", duration=(g["time_s"].to_numpy()[ok] * 1e9).astype("timedelta64[ns]")))
        rr.send_columns(f"{prefix}/{sig}/{lb}", indexes=idx, columns=rr.Scalars.columns(scalars=y[ok]), recording=rec)


def log_runup_comparison(c, rec) -> None:
    """A run-up comparison's order cuts, ``runup/measured/...`` and ``runup/simulated/...``, on the
    ``speed_rpm`` timeline (amplitude against speed)."""
    ru = c.runup
    for side in ("measured", "simulated"):
        fr = ru.get(f"_cuts_{side}")
        if fr is not None:
            _send_cuts(rec, f"runup/{side}", fr)


def _png(fig) -> str:
    import base64
    import io

    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=85)
    ps.pyplot().close(fig)
    return "data:image/png;base64," + base64.b64encode(buf.getvalue()).decode("ascii")


def report_section(c) -> str:
    """The run-up section of the compare report (``c.runup``, rigpipe.compare.runup): the
    resonance table, order cuts measured against simulated, and the measured Campbell diagram
    with the model's natural frequencies."""
    import pandas as pd

    ru = getattr(c, "runup", None) or {}
    if not ru:
        return ""
    esc = html.escape
    parts = ["<h2>Run-up: order cuts, measured vs simulated</h2>",
             f"<p>The model's quasi-static run-up along the measured speed trace ({esc(str(ru.get('profile_source', '')))}) "
             "went through the recording's chain and the same order tracking "
             f"({ru['settings']['revolutions']} revolutions per window, overlap {ru['settings']['overlap']:g}, Hann). "
             "Resonances are the peaks of each order cut (rigpipe.signal.orders); a resonance speed row is judged by "
             "the card's <code>res_speed</code> tolerance, an amplitude row by <code>res_amp</code>.</p>"]
    rows = [r for r in c.runup_rows]
    if rows:
        from rigpipe.compare.table import rows_table

        head, cells = rows_table(rows)
        parts.append("<table><tr>" + "".join(f"<th>{esc(h)}</th>" for h in head) + "</tr>"
                     + "".join("<tr>" + "".join(f"<td>{esc(str(x))}</td>" for x in r) + "</tr>" for r in cells)
                     + "</table>")
    mc, sc = ru.get("_cuts_measured"), ru.get("_cuts_simulated")
    if mc is not None:
        with ps.style():
            for sig in ru.get("signals", []):
                labels = [lb for lb in ru["orders"] if lb.startswith("mesh")]
                fig = figure_order_cuts(mc, sig, labels, sim_cuts=sc, resonances=ru.get("measured_resonances"))
                parts.append(f'<img alt="order cuts {esc(sig)}" src="{_png(fig)}">')
            wf = ru.get("_waterfall_measured")
            if isinstance(wf, pd.DataFrame) and not wf.empty:
                for sig in ru.get("signals", [])[:2]:
                    fig = figure_campbell(wf, sig, ru["orders"], natural_hz=ru.get("natural_frequencies_hz"),
                                          max_hz=ru.get("cutoff_hz"))
                    parts.append(f'<img alt="Campbell {esc(sig)}" src="{_png(fig)}">')
    for n in ru.get("notes") or []:
        parts.append(f"<p class='warn'>{esc(n)}</p>")
    return "\n".join(parts)
