"""``rigpipe sim optimise``: brute-force grid search or NSGA-II over a card's gear pair.
A thin layer over :mod:`rigpipe.dynamics.optimise`."""
from __future__ import annotations

import json
import sys
from pathlib import Path
from typing import List, Optional

import typer

from rigpipe.errors import InputError
from rigpipe.fsutil import atomic_write_text

HELP = """Search a card's gear pair for the best modification / geometry.

--method grid: every point of the grid (--vary NAME=START:STOP:N, as sim map),
the feasible one with the smallest --objective (seed 000's brute-force search).
--method nsga2: NSGA-II (pymoo) over --vary NAME=LO:HI, two or more
--objective, seed 001's settings by default (population 50, 20 generations,
crossover 0.9, mutation 0.1), seeded (--seed) and reproducible; prints and
writes the Pareto front.

Objectives: the sim map objectives (lste_pp, lste_h1..5, vef_pp, k_mean, k_min,
peak_line_load, unloaded_share_max, ...) and the dynamic rms_mesh_force, rms_dte,
rms_loa_acc at --speed-rpm (default the card's operating point).
--constraint NAME>=BOUND or NAME<=BOUND on any objective or on eps_alpha,
eps_gamma, top_land_mn (normal tip thickness / m_n), undercut_margin (x - x_min).
An impossible geometry (interference, pointed tip, εα < 1) is infeasible.
Evaluations run in parallel (--workers, or --scheduler for dask).

Examples:

  rigpipe sim optimise --model seed000_fe --method grid --vary bias_um=0:30:16 --vary bias_length_mm=4:20:9 --objective vef_pp

  rigpipe sim optimise --model seed001_subway --method nsga2 --vary profile_shift.pinion=0:0.4 --vary profile_shift.gear=-0.4:0 --objective rms_mesh_force --objective rms_dte --constraint eps_alpha>=1.2 --out front.json --plot front.png
"""


#: table header (SI unit suffix) of the dynamic objectives
_COL = {"rms_mesh_force": "rms_mesh_force_N", "rms_dte": "rms_dte_m", "rms_loa_acc": "rms_loa_acc_m_per_s2"}


def _fmt(v: float) -> str:
    return f"{v:.5g}"


def optimise_cmd(
    model: str = typer.Option(..., "--model", "-m", help="model card name or path to a .toml"),
    method: str = typer.Option("grid", "--method", help="grid | nsga2"),
    vary: List[str] = typer.Option(..., "--vary", help="grid: NAME=START:STOP:N; nsga2: NAME=LO:HI"),
    objective: List[str] = typer.Option(..., "--objective", help="objective(s) to minimise"),
    constraint: List[str] = typer.Option([], "--constraint", help="NAME>=BOUND or NAME<=BOUND"),
    rig: Optional[Path] = typer.Option(None, "--rig", help="rig description: baseline gear pair and torque"),
    torque_Nm: Optional[float] = typer.Option(None, "--torque-Nm", help="pinion torque, N·m"),
    speed_rpm: Optional[float] = typer.Option(None, "--speed-rpm", help="pinion speed for dynamic objectives"),
    population: int = typer.Option(50, "--population", help="nsga2 population size"),
    generations: int = typer.Option(20, "--generations", help="nsga2 generations"),
    crossover: float = typer.Option(0.9, "--crossover", help="nsga2 crossover probability (SBX)"),
    mutation: float = typer.Option(0.1, "--mutation", help="nsga2 mutation probability (polynomial)"),
    seed: int = typer.Option(1, "--seed", help="nsga2 random seed"),
    out: Optional[Path] = typer.Option(None, "--out", help="JSON of the result (front / all grid points)"),
    plot: Optional[Path] = typer.Option(None, "--plot", help="PNG: Pareto front (nsga2) or the grid (grid)"),
    scheduler: Optional[str] = typer.Option(None, "--scheduler", help="dask.distributed scheduler address"),
    workers: Optional[int] = typer.Option(None, "--workers", help="local worker processes (default: cores)"),
    as_json: bool = typer.Option(False, "--json", help="one JSON object on stdout"),
    quiet: bool = typer.Option(False, "--quiet", "-q"),
):
    from rigpipe.cli.sim_dynamics import _spec_and_op, ltca_line
    from rigpipe.dynamics.design_map import COLUMNS, parse_vary
    from rigpipe.dynamics.optimise import optimise_grid, optimise_nsga2, parse_bounds, parse_constraint
    from rigpipe.dynamics.sweep import make_executor

    if method not in ("grid", "nsga2"):
        raise InputError(f"--method {method}: must be 'grid' or 'nsga2'")
    if workers is not None and workers < 1:
        raise InputError(f"--workers: must be >= 1, got {workers}")
    cons = [parse_constraint(c) for c in constraint]
    card, spec, rpm0, tq0 = _spec_and_op(model, rig)
    tq = torque_Nm if torque_Nm is not None else tq0
    rpm = speed_rpm if speed_rpm is not None else rpm0
    if method == "grid":
        if len(objective) != 1:
            raise InputError(f"--objective: grid search takes one objective (got {len(objective)})")
        axes = [parse_vary(v) for v in vary]
    else:
        bounds = [parse_bounds(v) for v in vary]
    ex = make_executor(scheduler, workers)
    try:
        if method == "grid":
            res = optimise_grid(card, axes, objective[0], cons, spec=spec, torque_Nm=tq, speed_rpm=rpm, executor=ex)
        else:
            res = optimise_nsga2(card, bounds, objective, cons, spec=spec, torque_Nm=tq, speed_rpm=rpm, executor=ex,
                                 pop_size=population, generations=generations, crossover=crossover,
                                 mutation=mutation, seed=seed)
    finally:
        if hasattr(ex, "close"):
            ex.close()
    doc = {"card": card.name, **res.to_dict()}
    from rigpipe.derive import _finite

    text = json.dumps(_finite(doc), default=float, allow_nan=False)   # NaN (e.g. no contact loss) -> null
    if out is not None:
        atomic_write_text(out, text + "\n")
    if plot is not None:
        face = spec.face_width if spec is not None else card.gear_pair.face_width
        _plot(res, plot, f"{card.name}: {method}, {res.meta['pinion_torque_Nm']:.0f} N·m\n{ltca_line(res.meta['ltca'])}",
              face)
    if as_json:
        sys.stdout.write(text + "\n")
        return
    if quiet:
        return
    from rigpipe.cli.console import make_table, out_console, print_table

    con = out_console()
    names = list(res.best[0]["x"]) if res.best else [a for a in (vary or [])]
    title = (f"{card.name}: {method}, {res.meta['n_evaluations']} evaluations, "
             f"{res.meta['pinion_torque_Nm']:.0f} N·m" + (f", {res.meta['speed_rpm']:.0f} rpm" if res.meta.get("speed_rpm") else "")
             + f"\n{ltca_line(res.meta['ltca'])}")
    if res.meta["constraints"]:
        title += "\nconstraints: " + ", ".join(res.meta["constraints"])
    cols = names + [_COL.get(o, COLUMNS.get(o, o)) for o in res.objectives]
    rows = [[_fmt(b["x"][n]) for n in names] + [_fmt(v) for v in b["f"]] for b in res.best[:20]]
    print_table(con, make_table(cols, rows, right=cols),
                title=title + ("\nPareto front" if method == "nsga2" else "\nbest feasible point"))
    if not res.best or (method == "nsga2" and not res.meta.get("feasible", True)):
        con.print("no feasible design: every point violates a constraint or has an impossible geometry")
    if method == "grid":
        con.print(f"{res.meta['n_feasible']} of {res.meta['n_evaluations']} points feasible")
    if out is not None:
        con.print(f"wrote {out}")


def optimise_figure(res, title: str, face_width: float):
    """The search as a matplotlib figure in the rigpipe style (:mod:`rigpipe.viz.plotstyle`): the
    Pareto front of the first two objectives (nsga2), or the feasible grid points coloured by the
    objective with the best one (★) (grid). Objectives are shown in the units of ``sim map``
    (:func:`rigpipe.cli.sim_map.objective_label`: µm, N/(mm·µm), m/s², ...; stiffness per
    ``face_width``), design variables in the unit their name carries
    (:func:`rigpipe.viz.plotstyle.parameter_label`)."""
    import numpy as np

    from rigpipe.cli.sim_map import _display, objective_label
    from rigpipe.viz import plotstyle

    def shown(o, v, points=None):
        """Objective values in display units; stiffness per face width uses each point's own
        face width when face_width_mm is a design variable."""
        v = np.asarray(v, dtype=float)
        if points is not None and any("face_width_mm" in p for p in points):
            b = np.array([p.get("face_width_mm", face_width * 1e3) * 1e-3 for p in points], dtype=float)
            return np.array([_display(o, vi, bi) for vi, bi in zip(v, b)])
        return _display(o, v, face_width)

    with plotstyle.style() as plt:
        fig, ax = plt.subplots(figsize=(6.5, 4.8), layout="constrained")
        if res.method == "nsga2":
            F = np.array([b["f"] for b in res.best], dtype=float).reshape(-1, len(res.objectives))
            xs = [b["x"] for b in res.best]
            ax.plot(shown(res.objectives[0], F[:, 0], xs), shown(res.objectives[1], F[:, 1], xs), "o", ms=5,
                    label="Pareto front")
            ax.set_xlabel(objective_label(res.objectives[0])); ax.set_ylabel(objective_label(res.objectives[1]))
            if len(F):
                ax.legend()
        else:
            o = res.objectives[0]
            rows = [r for r in res.evaluations if r["feasible"]]
            names = list(res.evaluations[0]["x"])
            x = np.array([r["x"][names[-1]] for r in rows], dtype=float)
            f = shown(o, [r["f"][0] for r in rows], [r["x"] for r in rows])
            if len(names) > 1:
                ax.grid(False)
                sc = ax.scatter(x, [r["x"][names[0]] for r in rows], c=f, cmap="viridis", s=40)
                fig.colorbar(sc, ax=ax, label=objective_label(o))
                ax.set_ylabel(plotstyle.parameter_label(names[0]))
            else:
                ax.plot(x, f, "o-")
                ax.set_ylabel(objective_label(o))
            if res.best:
                b = res.best[0]
                best_y = b["x"][names[0]] if len(names) > 1 else float(shown(o, [b["f"][0]], [b["x"]])[0])
                ax.plot(b["x"][names[-1]], best_y, "r*",
                        ms=16, mec="k", label="best feasible point")
                ax.legend()
            ax.set_xlabel(plotstyle.parameter_label(names[-1]))
        ax.set_title(title, fontsize=8)
    return fig


def _plot(res, path: Path, title: str, face_width: float) -> None:
    """Write :func:`optimise_figure` as PNG, atomically (:func:`rigpipe.viz.plotstyle.save`)."""
    from rigpipe.viz import plotstyle

    with plotstyle.style():
        plotstyle.save(optimise_figure(res, title, face_width), path)


def register(sim_app: typer.Typer) -> None:
    sim_app.command("optimise", help=HELP)(optimise_cmd)
