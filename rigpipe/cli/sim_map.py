"""``rigpipe sim map``: design maps of a card's gear pair. A thin layer over
:func:`rigpipe.dynamics.design_map.design_map`."""
from __future__ import annotations

import json
import math
import sys
from pathlib import Path
from typing import List, Optional

import typer

from rigpipe.errors import InputError
from rigpipe.fsutil import atomic_path, atomic_write_text

HELP = """Loaded-contact objectives over a grid of modification, error, geometry and torque values.

Every point is one LTCA of the card's pair (the card's LTCA configuration,
printed) plus the static solution of the card's system for the vibration
exciting force. --vary NAME=START:STOP:N, one to three times (full grid);
NAME.pinion / NAME.gear for one gear only. Names: tip_relief_um,
tip_relief_length_mm, root_relief_um, root_relief_length_mm, crowning_um,
end_relief_um, end_relief_length_mm, bias_um, bias_length_mm, helix_slope_um,
profile_slope_um, misalignment_um, profile_shift, face_width_mm,
helix_angle_deg, torque_Nm, coupling_length_mm (the LTCA's face-coupling λ),
bias_amount_ratio (Ca as a fraction of the unmodified mean LSTE), bias_length_ratio
(L as a fraction of half the plane-of-action extent; seed 000's readings).

Objectives (--objective, minimised; --maximise): lste_pp, lste_mean,
lste_h1..lste_h5 (mesh harmonics of the LSTE), vef_pp (vibration exciting force,
seed 000), k_mean, k_min, unloaded_share_max, peak_line_load, contact_loss_tau;
with --speed-rpm also rms_mesh_force, rms_dte, rms_loa_acc (steady state of the
card's model at that speed, each point one simulation) and loa_rms_change (RMS LOA
acceleration over that of the point's pair with no modification, − 1; shown in %).

The baseline pair's own point (the card's or --rig's values of the axes) is marked
on the heat map (orange diamond) and reported; --target VALUE draws the iso-line of
that objective value (display units: --target -53 for −53 %); a third axis with at
most 4 values gives one panel per value.

--out FILE.parquet writes the grid (one row per point, SI column suffixes) and
FILE.json (the same rows with the metadata); --plot FILE.png the heat map of the
objective with iso-lines and the optimum marked (a line for one parameter); with
torque_Nm as one of two parameters also FILE_harris.png, the objective against
torque for each value of the other (a Harris plot); --html FILE.html one
self-contained page (embedded PNG heat maps, the best points, the configuration).
Points run in parallel: local processes (--workers) or a dask cluster (--scheduler).

Examples:

  rigpipe sim map --model seed000_fe --vary bias_um=0:20:11 --vary bias_length_mm=0:20:11 --objective vef_pp --plot map.png

  rigpipe sim map --model seed003_rig --vary tip_relief_um=0:40:9 --vary tip_relief_length_mm=2:14:7 --out map.parquet

  rigpipe sim map --model seed002_automotive --vary torque_Nm=50:400:8 --json
"""


def _disp(objective: str):
    """(unit label, SI → display factor) of an objective."""
    from rigpipe.dynamics.design_map import UNITS

    unit, f = UNITS.get(objective, ("", 1.0))
    return unit, f


#: readable names of the objectives, for axis labels (the unit comes from design_map.UNITS)
OBJECTIVE_NAMES = {"lste_pp": "LSTE peak-to-peak", "lste_mean": "mean LSTE",
                   **{f"lste_h{h}": f"LSTE mesh harmonic {h}" for h in range(1, 6)},
                   "vef_pp": "vibration exciting force peak-to-peak", "k_mean": "mean mesh stiffness per face width",
                   "k_min": "minimum mesh stiffness per face width", "contact_loss": "contact loss",
                   "contact_loss_tau": "contact loss share of the mesh cycle",
                   "contact_loss_xi": "contact loss position", "unloaded_share_max": "largest unloaded share",
                   "peak_line_load": "peak line load", "rms_mesh_force": "RMS dynamic mesh force",
                   "rms_dte": "RMS DTE", "rms_loa_acc": "RMS LOA acceleration",
                   "loa_rms_change": "change of the RMS LOA acceleration"}


def objective_label(objective: str) -> str:
    """Axis label of an objective with its shown unit (``"LSTE peak-to-peak (µm)"``); a
    dimensionless objective is labelled ``(–)``."""
    from rigpipe.viz.plotstyle import label

    unit, _ = _disp(objective)
    return label(OBJECTIVE_NAMES.get(objective, objective.replace("_", " ")), unit or "–")


def _display(objective: str, v, face_width: float):
    unit, f = _disp(objective)
    if f is None:                    # stiffness per face width, N/(mm·µm)
        return v / face_width * 1e-9
    return v * f


def _panels(dm, opt) -> list[tuple[int, ...]]:
    """Index of the axes beyond the first two for each heat-map panel: one panel per value of a
    third axis with at most 4 values (e.g. with and without end relief), else the optimum's."""
    import numpy as np

    idx = np.unravel_index(opt["index"], dm.shape)
    if len(dm.axes) == 3 and len(dm.axes[2].values) <= 4:
        return [(i,) for i in range(len(dm.axes[2].values))]
    return [tuple(int(i) for i in idx[2:])]


def map_figure(dm, objective: str, opt: dict, face_width: float, title: str, target: float | None = None):
    """The map as a matplotlib figure in the rigpipe style (:mod:`rigpipe.viz.plotstyle`): heat
    map(s) of the objective over the first two axes with iso-lines, the optimum (★), the baseline
    pair's own point (◆, ``meta["baseline_point"]``) and, with ``target`` (display units), the
    iso-line of that value (red dashed); a line for one axis. Every axis and the colour bar are
    labelled with their unit (:func:`rigpipe.viz.plotstyle.parameter_label`, :func:`objective_label`)."""
    import numpy as np

    from rigpipe.viz import plotstyle

    unit, _ = _disp(objective)
    zlabel = objective_label(objective)
    z = _display(objective, dm.grid(objective).astype(float), face_width)
    base = dm.meta.get("baseline_point") or {}
    a0 = dm.axes[0]
    with plotstyle.style() as plt:
        if len(dm.axes) == 1:
            fig, ax = plt.subplots(figsize=(7, 5), layout="constrained")
            ax.plot(a0.values, z, "o-", lw=1.4, ms=3)
            ax.plot(opt["point"][a0.name], _display(objective, opt["value"], face_width), "r*", ms=14, label="optimum")
            if target is not None:
                ax.axhline(target, color="r", ls="--", lw=1, label=f"target {target:g} {unit}")
            ax.set_xlabel(plotstyle.parameter_label(a0.name)); ax.set_ylabel(zlabel); ax.legend()
            ax.set_title(title, fontsize=8)
            return fig
        a1 = dm.axes[1]
        panels = _panels(dm, opt)
        fig, axs = plt.subplots(1, len(panels), figsize=(6.2 * len(panels) + 0.8, 5), squeeze=False,
                                layout="constrained")
        finite = z[np.isfinite(z)]
        vmin, vmax = (float(finite.min()), float(finite.max())) if finite.size else (0.0, 1.0)
        x, y = np.asarray(a1.values), np.asarray(a0.values)
        opt_idx = tuple(int(i) for i in np.unravel_index(opt["index"], dm.shape)[2:])
        for ax, rest in zip(axs[0], panels):
            ax.grid(False)                                   # a heat map needs no grid over it
            sl = z[(slice(None), slice(None)) + rest]
            pc = ax.pcolormesh(x, y, sl, shading="nearest", cmap="viridis", vmin=vmin, vmax=vmax)
            ok = np.isfinite(sl)
            if min(sl.shape) >= 2 and ok.all() and np.ptp(sl) > 0:
                cs = ax.contour(x, y, sl, levels=8, colors="w", linewidths=0.8)
                ax.clabel(cs, fontsize=7, fmt="%.3g")
                if target is not None and sl.min() <= target <= sl.max():
                    ct = ax.contour(x, y, sl, levels=[target], colors="r", linewidths=1.8, linestyles="--")
                    ax.clabel(ct, fontsize=8, fmt=lambda v: f"target {v:g} {unit}")
            if rest == opt_idx:
                ax.plot(opt["point"][a1.name], opt["point"][a0.name], "r*", ms=16, mec="k", label="optimum")
            bx, by = base.get(a1.name), base.get(a0.name)
            on_panel = all(base.get(a.name) is not None and math.isclose(base[a.name], a.values[i], abs_tol=1e-9)
                           for a, i in zip(dm.axes[2:], rest))
            if bx is not None and by is not None and on_panel:
                ax.plot(bx, by, "D", color="orange", ms=9, mec="k", label="baseline pair (as given)")
            ax.set_xlabel(plotstyle.parameter_label(a1.name)); ax.set_ylabel(plotstyle.parameter_label(a0.name))
            if len(dm.axes) > 2:
                ax.set_title(", ".join(f"{plotstyle.parameter_label(a.name)} = {a.values[i]:g}"
                                       for a, i in zip(dm.axes[2:], rest)), fontsize=8)
            if ax.get_legend_handles_labels()[0]:
                ax.legend(loc="upper right", fontsize=7)
        cb = fig.colorbar(pc, ax=list(axs[0]), label=zlabel)
        if target is not None:
            if vmin <= target <= vmax:
                cb.ax.axhline(target, color="r", ls="--", lw=2)
                msg = f"red dashed: target {target:g} {unit}"
            else:
                msg = (f"target {target:g} {unit} not reached anywhere on the map "
                       f"(range {vmin:.3g} … {vmax:.3g} {unit})")
            fig.text(0.01, 0.005, msg, fontsize=8, color="r", ha="left", va="bottom")
        fig.suptitle(title, fontsize=8)
    return fig


def plot_map(dm, objective: str, opt: dict, path: Path, face_width: float, title: str,
             target: float | None = None) -> None:
    """Write :func:`map_figure` as PNG, atomically (:func:`rigpipe.viz.plotstyle.save`)."""
    from rigpipe.viz import plotstyle

    with plotstyle.style():
        plotstyle.save(map_figure(dm, objective, opt, face_width, title, target), path)


def harris_figure(dm, objective: str, face_width: float, title: str):
    """Harris-style plot (Harris, "Dynamic loads on the teeth of spur gears", Proc. IMechE 172
    (1958): transmission error against load for chosen modifications): when ``torque_Nm`` is one
    of two axes, the objective against torque, one line per value of the other axis, in the
    rigpipe style. None when the grid has no torque axis."""
    names = [a.name for a in dm.axes]
    if len(names) != 2 or "torque_Nm" not in names:
        return None
    from rigpipe.viz import plotstyle

    it = names.index("torque_Nm")
    other = dm.axes[1 - it]
    z = _display(objective, dm.grid(objective).astype(float), face_width)
    z = z if it == 1 else z.T                      # rows: the other axis, columns: torque
    other_label = plotstyle.parameter_label(other.name)
    with plotstyle.style() as plt:
        fig, ax = plt.subplots(figsize=(6.5, 4.5), layout="constrained")
        for j, v in enumerate(other.values):
            ax.plot(dm.axes[it].values, z[j], "o-", ms=3, lw=1.2, label=f"{other_label} = {v:g}")
        ax.set_xlabel(plotstyle.parameter_label("torque_Nm")); ax.set_ylabel(objective_label(objective))
        ax.legend(fontsize=7)
        ax.set_title(title, fontsize=8)
    return fig


def plot_harris(dm, objective: str, path: Path, face_width: float, title: str) -> Path | None:
    """:func:`harris_figure` written next to ``path`` as ``<stem>_harris.png`` (atomically); None
    when the grid has no torque axis."""
    from rigpipe.viz import plotstyle

    fig = harris_figure(dm, objective, face_width, title)
    if fig is None:
        return None
    out = Path(path).with_name(Path(path).stem + "_harris.png")
    with plotstyle.style():
        return plotstyle.save(fig, out)


def map_cmd(
    model: str = typer.Option(..., "--model", "-m", help="model card name or path to a .toml"),
    vary: List[str] = typer.Option(..., "--vary", help="NAME=START:STOP:N (repeat for a grid)"),
    rig: Optional[Path] = typer.Option(None, "--rig", help="rig description: baseline gear pair and torque"),
    torque_Nm: Optional[float] = typer.Option(None, "--torque-Nm", help="pinion torque, N·m"),
    objective: str = typer.Option("lste_pp", "--objective", help="objective minimised (see above)"),
    speed_rpm: Optional[float] = typer.Option(None, "--speed-rpm",
                                              help="also the dynamic RMS (mesh force, DTE, LOA acc.) at this speed"),
    maximise: bool = typer.Option(False, "--maximise", help="maximise the objective instead"),
    out: Optional[Path] = typer.Option(None, "--out", help="Parquet of the grid (+ the same stem .json)"),
    plot: Optional[Path] = typer.Option(None, "--plot", help="PNG heat map with iso-lines and the optimum"),
    html_path: Optional[Path] = typer.Option(None, "--html", help="self-contained HTML page: heat maps, best points, configuration"),
    target: Optional[float] = typer.Option(None, "--target",
                                           help="draw the iso-line of this objective value (display units, e.g. -53 for %)"),
    scheduler: Optional[str] = typer.Option(None, "--scheduler", help="dask.distributed scheduler address"),
    workers: Optional[int] = typer.Option(None, "--workers", help="local worker processes (default: cores)"),
    as_json: bool = typer.Option(False, "--json", help="one JSON object on stdout"),
    quiet: bool = typer.Option(False, "--quiet", "-q"),
):
    from rigpipe.cli.sim_dynamics import _spec_and_op, ltca_line
    from rigpipe.dynamics.design_map import COLUMNS, DYNAMIC, OBJECTIVES, RELATIVE, design_map, parse_vary
    from rigpipe.dynamics.sweep import make_executor

    allowed = [o for o in OBJECTIVES if o != "contact_loss"] + list(DYNAMIC) + list(RELATIVE)
    if objective not in allowed:
        raise InputError(f"--objective {objective}: not one of {', '.join(allowed)}")
    if target is not None and not math.isfinite(target):
        raise InputError(f"--target: must be a finite number, got {target}")
    if html_path is not None and html_path.suffix.lower() not in (".html", ".htm"):
        raise InputError(f"--html {html_path}: must end in .html")
    if (objective in DYNAMIC or objective in RELATIVE) and speed_rpm is None:
        raise InputError(f"--objective {objective}: a dynamic objective needs --speed-rpm")
    if len(vary) > 3:
        raise InputError(f"--vary: at most 3 parameters (got {len(vary)})")
    if out is not None and out.suffix != ".parquet":
        raise InputError(f"--out {out}: must end in .parquet (the JSON goes next to it)")
    if workers is not None and workers < 1:
        raise InputError(f"--workers: must be >= 1, got {workers}")
    axes = [parse_vary(v) for v in vary]
    card, spec, _, tq0 = _spec_and_op(model, rig)
    tq = torque_Nm if torque_Nm is not None else tq0
    ex = make_executor(scheduler, workers)
    try:
        if as_json or quiet:
            dm = design_map(card, axes, spec=spec, torque_Nm=tq, executor=ex, speed_rpm=speed_rpm)
        else:
            from rich.progress import Progress

            with Progress(transient=True) as prog:
                task = prog.add_task(f"map {card.name} on {ex.workers} worker(s)", total=None)
                dm = design_map(card, axes, spec=spec, torque_Nm=tq, executor=ex, speed_rpm=speed_rpm,
                                progress=lambda d, t: prog.update(task, completed=d, total=t))
    finally:
        if hasattr(ex, "close"):
            ex.close()
    opt = dm.optimum(objective, maximise)
    ltca = {**dm.meta["ltca"], "lste_pp_um": float(dm.values["lste_pp"][opt["index"]]) * 1e6}
    doc = {"card": card.name, "objective": objective, "maximise": maximise,
           "optimum": {**opt, "column": COLUMNS[objective]}, "meta": dm.meta, "rows": dm.rows()}
    from rigpipe.derive import _finite

    text = json.dumps(_finite(doc), default=float, allow_nan=False)   # NaN (e.g. no contact loss) -> null
    if out is not None:
        import pyarrow as pa
        import pyarrow.parquet as pq

        rows = dm.rows()
        table = pa.table({k: [r[k] for r in rows] for k in rows[0]})
        table = table.replace_schema_metadata({b"rigpipe.map": json.dumps(
            {k: v for k, v in doc.items() if k != "rows"}).encode()})
        with atomic_path(out) as tmp:
            pq.write_table(table, tmp)
        atomic_write_text(out.with_suffix(".json"), text + "\n")
    face = spec.face_width if spec is not None else card.gear_pair.face_width
    unit, _ = _disp(objective)
    tq_text = "torque varied" if any(a.name == "torque_Nm" for a in dm.axes) else \
        f"{dm.meta['pinion_torque_Nm']:.0f} N·m"
    title = (f"{card.name}: {objective} over {' × '.join(a.name for a in dm.axes)}, "
             f"{tq_text}\n{ltca_line(ltca)} (optimum)"
             + ("\nλ varied (coupling_length_mm axis)" if any(a.base == "coupling_length_mm" for a in dm.axes) else ""))
    harris = None
    if plot is not None:
        plot_map(dm, objective, opt, plot, face, title, target)
        harris = plot_harris(dm, objective, plot, face, title)
    cols, rows = best_rows(dm, objective, maximise, face)
    p = ", ".join(f"{k} = {x:g}" for k, x in opt["point"].items())
    opt_line = (f"optimum ({'max' if maximise else 'min'} {objective}): {p}: "
                f"{_display(objective, opt['value'], face):.4g} {unit}")
    notes = map_notes(dm, objective, face, target)
    if html_path is not None:
        write_map_html(html_path, dm, objective, opt, face, title, target, cols, rows, [opt_line] + notes)
    if as_json:
        sys.stdout.write(text + "\n")
        return
    if quiet:
        return
    from rigpipe.cli.console import make_table, out_console, print_table

    con = out_console()
    print_table(con, make_table(cols, rows, right=cols),
                title=f"{title}\nbest {len(rows)} of {dm.meta['n_points']} points ({dm.meta['workers']} worker(s))")
    con.print(opt_line)
    for line in notes:
        con.print(line)
    if out is not None:
        con.print(f"wrote {out} and {out.with_suffix('.json')}")
    if harris is not None:
        con.print(f"wrote {harris} ({objective} against torque per {dm.axes[0].name if dm.axes[1].name == 'torque_Nm' else dm.axes[1].name})")
    if html_path is not None:
        con.print(f"wrote {html_path}")


def best_rows(dm, objective: str, maximise: bool, face: float, n: int = 10) -> tuple[list[str], list[list[str]]]:
    """Header and rows of the best ``n`` points (the console table and the HTML page)."""
    import numpy as np

    unit, _ = _disp(objective)
    v = np.asarray(dm.values[objective], float)
    order = np.argsort(-v if maximise else v, kind="stable")
    order = [i for i in order if math.isfinite(v[i])][:n]
    cols = [a.name for a in dm.axes] + ["LSTE p-p µm", "VEF p-p N", "mean k N/(mm·µm)", "contact loss",
                                         "line load N/mm"]
    extra = objective not in ("lste_pp", "vef_pp", "k_mean", "peak_line_load")
    if extra:
        cols.append(f"{objective} {unit}")
    rows = []
    for i in order:
        vals = dm.values
        row = [f"{dm.points[i][a.name]:.4g}" for a in dm.axes]
        row += [f"{vals['lste_pp'][i] * 1e6:.4g}", f"{vals['vef_pp'][i]:.4g}",
                f"{vals['k_mean'][i] / face * 1e-9:.4g}", "yes" if vals["contact_loss"][i] else "no",
                f"{vals['peak_line_load'][i] * 1e-3:.4g}"]
        if extra:
            row.append(f"{_display(objective, vals[objective][i], face):.4g}")
        rows.append(row)
    return cols, rows


def map_notes(dm, objective: str, face: float, target: float | None) -> list[str]:
    """Lines under the table: the baseline pair's own point on the grid (if it is a grid point),
    the unmodified reference of a relative objective, whether the target is reached."""
    import numpy as np

    unit, _ = _disp(objective)
    out = []
    base = dm.meta.get("baseline_point") or {}
    if base and all(v is not None for v in base.values()):
        for i, p in enumerate(dm.points):
            if all(math.isclose(p[k], base[k], abs_tol=1e-9) for k in base):
                out.append("baseline pair (as given): " + ", ".join(f"{k} = {x:g}" for k, x in base.items())
                           + f": {_display(objective, dm.values[objective][i], face):.4g} {unit}")
                break
    refs = dm.meta.get("unmodified_rms_loa_acc")
    if refs and objective == "loa_rms_change":
        out.append("unmodified pair: RMS LOA acceleration " + ", ".join(
            f"{r['rms_loa_acc_m_per_s2']:.4g} m/s²" + (f" ({', '.join(f'{k} = {v:g}' for k, v in r['at'].items())})"
                                                     if r["at"] else "") for r in refs[:6]))
    if target is not None:
        z = _display(objective, np.asarray(dm.values[objective], float), face)
        z = z[np.isfinite(z)]
        if z.size and z.min() <= target <= z.max():
            out.append(f"target {target:g} {unit}: reached (iso-line drawn)")
        elif z.size:
            out.append(f"target {target:g} {unit}: not reached on the grid (range {z.min():.4g} … {z.max():.4g} {unit})")
    return out


def write_map_html(path: Path, dm, objective: str, opt: dict, face: float, title: str, target: float | None,
                   cols: list[str], rows: list[list[str]], notes: list[str]) -> Path:
    """The map as one self-contained HTML page (embedded PNG heat map, and the Harris plot when
    torque is an axis; the best points; the notes; the configuration), written atomically."""
    import matplotlib.pyplot as plt

    from rigpipe.report.html import _CSS, _esc, _img, _kv, _png, _table

    figs = [_img(_png(map_figure(dm, objective, opt, face, title, target)), f"{objective} map")]
    if len(dm.axes) == 2 and "torque_Nm" in [a.name for a in dm.axes]:
        import tempfile

        with tempfile.TemporaryDirectory() as td:
            hp = plot_harris(dm, objective, Path(td) / "m.png", face, title)
            if hp is not None:
                import base64

                figs.append(_img("data:image/png;base64," + base64.b64encode(hp.read_bytes()).decode("ascii"),
                                 "Harris plot"))
    plt.close("all")
    meta = dm.meta
    conf = [("card", meta["card"]), ("model type", meta["model_type"]),
            ("pinion torque", f"{meta['pinion_torque_Nm']:g} N·m"),
            ("speed", "—" if not meta.get("speed_rpm") else f"{meta['speed_rpm']:g} rpm"),
            ("axes", "; ".join(f"{k}: {v[0]:g} … {v[-1]:g} ({len(v)})" for k, v in meta["axes"].items())),
            ("points", meta["n_points"]), ("executor", f"{meta['executor']}, {meta['workers']} worker(s)"),
            ("LTCA", ", ".join(f"{k} = {v}" for k, v in meta["ltca"].items() if k != "origin")),
            ("LTCA origin", ", ".join(f"{k}: {v}" for k, v in meta["ltca"]["origin"].items()))]
    parts = ["<!doctype html><html><head><meta charset='utf-8'>",
             f"<title>{_esc(meta['card'])}: {_esc(objective)} map</title><style>{_CSS}</style></head><body><main>",
             f"<h1>Design map: {_esc(meta['card'])}</h1>",
             f"<p class='sub'>{_esc(title)}</p>", "<h2>Map</h2>", *figs,
             "<h2>Best points</h2>", _table(cols, rows),
             "<ul>" + "".join(f"<li>{_esc(n)}</li>" for n in notes) + "</ul>",
             "<h2>Configuration</h2>", _kv(conf),
             "<footer>Written by rigpipe sim map. Self-contained: figures are embedded PNGs.</footer>",
             "</main></body></html>"]
    return atomic_write_text(path, "\n".join(parts))


def register(sim_app: typer.Typer) -> None:
    sim_app.command("map", help=HELP)(map_cmd)
