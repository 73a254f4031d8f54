"""The campaign's analysis and HTML report: trends, the effect of each variant, the model beside it.

Conditions. Recordings of one variant with the same condition are repeats. A condition is the
nominal speed and torque of the campaign file (when a recording has none: the measured value
rounded to 3 significant digits) plus the tags named in ``[campaign] conditions``.

Effect of a variant (:func:`effects`), per condition and metric, against the baseline variant:
the difference of the means, Δ = x̄_v − x̄_b, with a 95 % interval from Welch's t
(B. L. Welch, "The generalization of 'Student's' problem when several different population
variances are involved", Biometrika 34, 1947, eq. 9 (the Welch–Satterthwaite degrees of freedom)):
Δ ± t_{0.975,ν} · √(s_v²/n_v + s_b²/n_b), ν = (s_v²/n_v + s_b²/n_b)² / ((s_v²/n_v)²/(n_v−1) +
(s_b²/n_b)²/(n_b−1)), s² the sample variances (ddof 1). With fewer than two runs of either
side the spread of repeated runs is not known, and the interval is reported as unknown (None),
never guessed. The relative effect is Δ / x̄_b. The model's effect (``--model``) is the
difference of the card's means at the same conditions.

Report: one self-contained HTML file (figures as base64 PNGs in rigpipe's plot style,
:mod:`rigpipe.viz.plotstyle`; the compare report's table helpers and style sheet).
"""
from __future__ import annotations

import math
from pathlib import Path

import numpy as np

#: signals and metrics the report trends and judges (when present in the table)
REPORT_SIGNALS = ("te_m", "loa_acceleration_m_s2")
REPORT_METRICS = ("rms", "h1_amp", "h2_amp")
ESTIMATOR = ("difference of means (variant − baseline) with a Welch t 95 % interval over repeated runs; "
             "unknown with a single run on either side")


def _sig3(x: float) -> float:
    if x is None or not math.isfinite(x) or x == 0:
        return x
    return round(x, -int(math.floor(math.log10(abs(x)))) + 2)


def condition_frame(df, conditions: tuple[str, ...] = ()):
    """The steady recording rows that were processed, with ``cond_speed_rpm``, ``cond_torque_Nm`` and a
    readable ``condition`` label (module docstring)."""
    d = df[(df["row_kind"] == "recording") & (df["status"] != "failed")].copy()
    if "stationary" in d.columns:        # a run-up is no steady condition: its speed bins are plotted instead
        d = d[d["stationary"].astype("boolean").fillna(True).astype(bool)]
    if d.empty:
        d["cond_speed_rpm"] = d["cond_torque_Nm"] = d["condition"] = []
        return d
    ms = d["measured_speed_rpm"] if "measured_speed_rpm" in d else np.nan
    mt = d["measured_torque_Nm"] if "measured_torque_Nm" in d else np.nan
    d["cond_speed_rpm"] = d["speed_rpm"].where(d["speed_rpm"].notna(), ms.map(_sig3) if hasattr(ms, "map") else ms)
    d["cond_torque_Nm"] = d["torque_Nm"].where(d["torque_Nm"].notna(), mt.map(_sig3) if hasattr(mt, "map") else mt)

    def lab(r):
        parts = [f"{r['cond_speed_rpm']:g} rpm" if _finite(r["cond_speed_rpm"]) else "? rpm",
                 f"{r['cond_torque_Nm']:g} N·m" if _finite(r["cond_torque_Nm"]) else "? N·m"]
        parts += [f"{k}={r[k]}" for k in conditions if k in r]
        return ", ".join(parts)

    d["condition"] = d.apply(lab, axis=1)
    return d


def _finite(x) -> bool:
    try:
        return math.isfinite(float(x))
    except (TypeError, ValueError):
        return False


def metric_columns(df) -> list[str]:
    """The table's columns the report analyses: ``<signal>_<metric>`` of REPORT_SIGNALS and every
    accelerometer, for REPORT_METRICS."""
    sigs = [s for s in REPORT_SIGNALS] + sorted({c[: -len("_rms")] for c in df.columns
                                                 if c.startswith("acc_") and c.endswith("_m_s2_rms")})
    return [f"{s}_{m}" for s in sigs for m in REPORT_METRICS if f"{s}_{m}" in df.columns]


def welch_interval(a: np.ndarray, b: np.ndarray, level: float = 0.95) -> tuple[float, float | None, float | None, float | None]:
    """(Δ = mean(a) − mean(b), lower, upper, ν) of Welch's t interval (module docstring);
    the bounds and ν are None when either side has fewer than two values."""
    from scipy import stats

    a, b = np.asarray(a, float), np.asarray(b, float)
    d = float(a.mean() - b.mean())
    if a.size < 2 or b.size < 2:
        return d, None, None, None
    va, vb = a.var(ddof=1) / a.size, b.var(ddof=1) / b.size
    se = math.sqrt(va + vb)
    if se == 0.0:
        return d, d, d, float(a.size + b.size - 2)
    nu = (va + vb) ** 2 / (va ** 2 / (a.size - 1) + vb ** 2 / (b.size - 1))
    t = float(stats.t.ppf(0.5 + level / 2, nu))
    return d, d - t * se, d + t * se, float(nu)


def effects(df, baseline: str, conditions: tuple[str, ...] = ()) -> list[dict]:
    """The effect of each variant against ``baseline`` per condition and metric (module docstring)."""
    d = condition_frame(df, conditions)
    out: list[dict] = []
    if d.empty:
        return out
    cols = metric_columns(d)
    keys = ["cond_speed_rpm", "cond_torque_Nm", *[k for k in conditions if k in d.columns]]
    for variant in sorted(set(d["variant"]) - {baseline}):
        for _, g in d[d["variant"].isin([variant, baseline])].groupby(keys, dropna=False, sort=True):
            gv, gb = g[g["variant"] == variant], g[g["variant"] == baseline]
            if gv.empty or gb.empty:
                continue
            for col in cols:
                a, b = gv[col].dropna().to_numpy(float), gb[col].dropna().to_numpy(float)
                if a.size == 0 or b.size == 0:
                    continue
                diff, lo, hi, nu = welch_interval(a, b)
                mb = float(b.mean())
                row = {"variant": variant, "baseline": baseline, "condition": g["condition"].iloc[0],
                       "speed_rpm": float(g["cond_speed_rpm"].iloc[0]), "torque_Nm": float(g["cond_torque_Nm"].iloc[0]),
                       "metric": col, "n_variant": int(a.size), "n_baseline": int(b.size),
                       "mean_variant": float(a.mean()), "mean_baseline": mb, "difference": diff,
                       "ci95_low": lo, "ci95_high": hi, "dof": nu,
                       "relative": diff / mb if mb else None,
                       "uncertainty": "Welch t 95 %" if lo is not None else
                       f"unknown: {min(a.size, b.size)} run on the {'variant' if a.size < 2 else 'baseline'} side"}
                mc = f"model_{col}"
                if mc in g.columns:
                    ma, mbm = gv[mc].dropna(), gb[mc].dropna()
                    if len(ma) and len(mbm):
                        row["model_difference"] = float(ma.mean() - mbm.mean())
                        row["model_relative"] = row["model_difference"] / float(mbm.mean()) if float(mbm.mean()) else None
                out.append(row)
    return out


# --------------------------------------------------------------------------- figures
def _unit_of(col: str) -> tuple[str, str]:
    """(readable quantity, SI unit) of a metric column ``<signal>_<metric>``."""
    from rigpipe.viz.plotstyle import column_unit, quantity_name

    for m in REPORT_METRICS:
        if col.endswith("_" + m):
            sig = col[: -len(m) - 1]
            what = {"rms": "RMS", "h1_amp": "mesh order 1", "h2_amp": "mesh order 2"}[m]
            return f"{quantity_name(sig)} {what}", column_unit(sig)
    return col, ""


def figure_trends(d, df_all, x: str, group: str) -> str | None:
    """Metric against ``x`` (``cond_speed_rpm`` | ``cond_torque_Nm``), a line per variant (and per
    level of ``group`` when it has several): means over repeats, error bars ± one standard deviation
    when repeated, the model dashed; run-up speed bins as thin lines (speed plots)."""
    from rigpipe.report.html import _png
    from rigpipe.viz import plotstyle as ps

    cols = [c for c in metric_columns(d) if not c.endswith("_h2_amp")]
    if not cols or d[x].nunique() < 1:
        return None
    levels = sorted(v for v in d[group].dropna().unique())
    bins = df_all[df_all["row_kind"] == "speed_bin"] if x == "cond_speed_rpm" else df_all.iloc[0:0]
    with ps.style():
        fig, axes = ps.subplots(len(cols), 1, width=8.0, row_height=2.3)
        for ax, col in zip(axes[:, 0], cols):
            q, unit = _unit_of(col)
            k, shown = ps.display_unit(unit)
            for vi, variant in enumerate(sorted(d["variant"].unique())):
                for lv in levels or [None]:
                    g = d[(d["variant"] == variant) & ((d[group] == lv) if lv is not None else True)]
                    s = g.groupby(x)[col].agg(["mean", "std", "count"]).dropna(subset=["mean"]).sort_index()
                    if s.empty:
                        continue
                    name = (variant or "(no variant)") + (f" @ {lv:g}" if len(levels) > 1 else "")
                    ax.errorbar(s.index, k * s["mean"], yerr=k * s["std"].where(s["count"] > 1).fillna(0.0),
                                marker="o", ms=3.5, capsize=2.5, label=name, color=f"C{vi}")
                    mc = f"model_{col}"
                    if mc in g.columns and g[mc].notna().any():
                        m = g.groupby(x)[mc].mean().dropna().sort_index()
                        ax.plot(m.index, k * m.to_numpy(), ls="--", color=f"C{vi}", label=f"{name} (model)")
            if col.endswith("_rms") and col in bins.columns and not bins.empty:
                for j, (_, b) in enumerate(bins.groupby("store")):
                    ax.plot(b["measured_speed_rpm"], k * b[col], lw=0.7, alpha=0.6, color="0.4",
                            label="run-up (speed bins)" if j == 0 else None)
            ax.set_ylabel(ps.label(q, shown))
            ax.legend(loc="best")
        axes[-1, 0].set_xlabel(ps.label("pinion speed" if x == "cond_speed_rpm" else "pinion torque",
                                        "rpm" if x == "cond_speed_rpm" else "N·m"))
        fig.tight_layout()
        return _png(fig)


def figure_effects(rows: list[dict]) -> str | None:
    """Relative effect (%) of each variant per condition with its 95 % interval; the model as a cross."""
    from rigpipe.report.html import _png
    from rigpipe.viz import plotstyle as ps

    cols = [c for c in dict.fromkeys(r["metric"] for r in rows) if not c.endswith("_h2_amp")]
    if not cols:
        return None
    with ps.style():
        fig, axes = ps.subplots(len(cols), 1, width=8.0, row_height=2.3)
        for ax, col in zip(axes[:, 0], cols):
            rs = [r for r in rows if r["metric"] == col and r["relative"] is not None]
            conds = list(dict.fromkeys(r["condition"] for r in rs))
            variants = sorted({r["variant"] for r in rs})
            w = 0.8 / max(1, len(variants))
            for vi, v in enumerate(variants):
                for r in (r for r in rs if r["variant"] == v):
                    xi = conds.index(r["condition"]) + (vi - (len(variants) - 1) / 2) * w
                    y = 100 * r["relative"]
                    if r["ci95_low"] is not None:
                        lo, hi = 100 * r["ci95_low"] / r["mean_baseline"], 100 * r["ci95_high"] / r["mean_baseline"]
                        ax.errorbar([xi], [y], yerr=[[y - min(lo, hi)], [max(lo, hi) - y]], fmt="o", color=f"C{vi}",
                                    capsize=3)
                    else:
                        ax.plot([xi], [y], "o", mfc="none", color=f"C{vi}")
                    if r.get("model_relative") is not None:
                        ax.plot([xi], [100 * r["model_relative"]], "x", color=f"C{vi}", ms=7)
                ax.plot([], [], "o", color=f"C{vi}", label=v)
            ax.axhline(0.0, color="0.3", lw=0.8)
            ax.set_xticks(range(len(conds)), conds, fontsize=7)
            ax.set_ylabel(f"{_unit_of(col)[0]}\nchange (%)")
            ax.legend(loc="best")
        fig.tight_layout()
        return _png(fig)


# --------------------------------------------------------------------------- HTML
def _fmt(v, unit: str = "") -> str:
    from rigpipe.compare.table import fmt
    from rigpipe.viz.plotstyle import display_unit

    if v is None or not _finite(v):
        return "—"
    k, _ = display_unit(unit)
    return fmt(float(v) * k)


def render_html(df, *, name: str = "", baseline: str | None = None, conditions: tuple[str, ...] = (),
                outcomes=None, model: str | None = None, effect_rows: list[dict] | None = None,
                settings: dict | None = None) -> str:
    """The campaign report as one HTML string."""
    from rigpipe.report.html import _CSS, _esc, _img, _kv, _table
    from rigpipe.viz.plotstyle import display_unit

    d = condition_frame(df, conditions)
    parts = ["<!DOCTYPE html><html lang='en'><head><meta charset='utf-8'>",
             f"<title>rigpipe campaign — {_esc(name or 'campaign')}</title><style>{_CSS}</style></head><body><main>",
             f"<h1>Campaign: {_esc(name or 'recordings')}</h1>"]
    n_rec = int((df["row_kind"] == "recording").sum())
    failed = df[(df["row_kind"] == "recording") & (df["status"] == "failed")]
    parts.append(f"<p class='sub'>{n_rec} recordings, {len(set(d['variant']))} variant(s), "
                 f"{d['condition'].nunique() if not d.empty else 0} condition(s); {len(failed)} failed"
                 + (f"; baseline <b>{_esc(baseline)}</b>" if baseline else "")
                 + (f"; model card <b>{_esc(model)}</b>" if model else "") + "</p>")
    if len(failed):
        parts.append("<ul class='fail'>" + "".join(
            f"<li>{_esc(Path(r['recording']).name)}: {_esc(r['error_class'])}: {_esc(r['error'])}</li>"
            for _, r in failed.iterrows()) + "</ul>")
    if not d.empty:
        parts.append("<h2>Trends</h2><p>Means over the repeated runs of each variant and condition; error bars "
                     "± one standard deviation where a condition was repeated"
                     + ("; dashed: the model card at each recording's measured operating point" if model else "")
                     + "; grey lines: speed bins of run-ups.</p>")
        for x, group, what in (("cond_speed_rpm", "cond_torque_Nm", "speed"),
                               ("cond_torque_Nm", "cond_speed_rpm", "torque")):
            if d[x].nunique() >= 2:
                uri = figure_trends(d, df, x, group)
                if uri:
                    parts.append(_img(uri, f"trends against {what}"))
    if baseline:
        parts.append(f"<h2>Effect of each variant against {_esc(baseline)}</h2>")
        parts.append(f"<p>Estimator: {_esc(ESTIMATOR)} (Welch 1947). Relative = difference / baseline mean."
                     + (" Model: the card's difference at the same conditions." if model else "") + "</p>")
        rows = effect_rows if effect_rows is not None else effects(df, baseline, conditions)
        if not rows:
            parts.append(f"<p>No condition has both the baseline {_esc(baseline)} and another variant.</p>")
        else:
            uri = figure_effects(rows)
            if uri:
                parts.append(_img(uri, "effects"))
            head = ["variant", "condition", "metric", "unit", "n (variant / baseline)", "baseline mean",
                    "variant mean", "difference", "95 % interval", "relative %"] + (["model relative %"] if model else [])
            cells = []
            for r in rows:
                unit = _unit_of(r["metric"])[1]
                shown = display_unit(unit)[1]
                ci = (f"[{_fmt(r['ci95_low'], unit)}, {_fmt(r['ci95_high'], unit)}]" if r["ci95_low"] is not None
                      else r["uncertainty"])
                rel = "—" if r["relative"] is None else f"{100 * r['relative']:+.1f}"
                c = [r["variant"], r["condition"], _unit_of(r["metric"])[0], shown, f"{r['n_variant']} / {r['n_baseline']}",
                     _fmt(r["mean_baseline"], unit), _fmt(r["mean_variant"], unit), _fmt(r["difference"], unit), ci, rel]
                if model:
                    mr = r.get("model_relative")
                    c.append("—" if mr is None else f"{100 * mr:+.1f}")
                cells.append(c)
            parts.append("<div class='wrap'>" + _table(head, cells) + "</div>")
    parts.append("<h2>Recordings</h2>")
    cells = []
    for _, r in df[df["row_kind"] == "recording"].iterrows():
        dr = d[d["store"] == r["store"]]
        cond = dr["condition"].iloc[0] if len(dr) else "—"
        cells.append([Path(str(r["recording"])).name, r["variant"] or "—", cond,
                      _fmt(r.get("measured_speed_rpm")), _fmt(r.get("measured_torque_Nm")),
                      _fmt(r.get("te_m_rms"), "m"), _fmt(r.get("loa_acceleration_m_s2_rms"), "m/s^2"),
                      _fmt(r.get("te_m_snr_db")), r["status"], str(r["store"])])
    parts.append("<div class='wrap'>" + _table(["recording", "variant", "condition", "speed [rpm]", "torque [N·m]",
                                                 "TE RMS [µm]", "LOA acc. RMS [m/s²]", "TE SNR [dB]", "status", "store"],
                                                cells) + "</div>")
    if settings:
        parts.append("<h2>Settings</h2>" + _kv(list(settings.items())))
    parts.append("<footer>rigpipe campaign: stores, table (campaign.parquet / campaign.csv) and this report; "
                 "input SHA-256 and processing-chain hashes in the table.</footer></main></body></html>")
    return "\n".join(parts)


def write_report(path: str | Path, html_text: str) -> Path:
    from rigpipe.fsutil import atomic_write_text, output_errors

    path = Path(path)
    with output_errors(path):
        atomic_write_text(path, html_text)
    return path
