"""``rigpipe compare``: a recording next to a bundled model, like with like.

A thin layer over :func:`rigpipe.compare_api.compare`.
"""
from __future__ import annotations

import json
import math
import sys
from pathlib import Path
from typing import Optional

import typer

HELP = """Compare a recording (or its store) with a bundled model card, like with like.

The model is built from the card plus the recording's rig description (gear pair, modifications, errors) and run at the measured operating point: the mean pinion speed from the encoders, the torque from the torque channel or else the rig description. What each sensor would see of the simulation (encoder angles, the accelerometers' mounting-point accelerations along their axes, the probe's axial motion) goes through the recording's own processing chain: same rate, filters, cut-off, windows and spectral settings.

Writes into --out (default <store>/compare_<card>/): comparison.json, report.html (self-contained) and compare.rrd (measured and simulated on the same timelines). With --baseline, also the effect of the change (e.g. unmodified -> modified), measured against simulated.

Examples:

  rigpipe compare recordings/seed003_modified.mcap --model seed003_rig --baseline recordings/seed003_unmodified.mcap

  rigpipe compare seed003_modified.rigpipe --model seed003_rig --out cmp/ --spawn

  rigpipe compare rec.mcap --model seed003_rig --json | jq '.rows[] | select(.metric=="rms")'

  rigpipe compare rec.mcap --model my_card.toml --use-card-pair

Verdict: every judged row of every table counts — this recording's metrics, the effect of the change and, with --baseline, the baseline's own metrics (a row is judged when the card gives it a tolerance). The same verdict is printed here, stored in comparison.json ("verdict"), shown in the report's header and in compare.rrd.

Exit codes: 0 = every judged row within tolerance (also when none is judged); 3 = at least one tolerance failed (all outputs are still written); 2 = input error; 1 = internal error.

Bundled cards: `rigpipe models`.
"""


def compare_cmd(
    rec_or_store: Path = typer.Argument(..., help="Recording file (.mcap, CAN log) or its .rigpipe store."),
    model: str = typer.Option(..., "--model", "-m", help="Model card: a bundled name (see `rigpipe models`) or a .toml path."),
    baseline: Optional[Path] = typer.Option(None, "--baseline", "-b",
                                            help="Second recording/store: tabulate the effect of the change baseline -> this one."),
    out: Optional[Path] = typer.Option(None, "--out", "-o", help="Output folder (default <store>/compare_<card>/)."),
    spawn: bool = typer.Option(False, "--spawn", help="Open the Rerun viewer on the written .rrd."),
    as_json: bool = typer.Option(False, "--json", help="Print comparison.json's content as one JSON object on stdout."),
    use_card_pair: bool = typer.Option(False, "--use-card-pair",
                                       help="Simulate the card's own gear pair even when it differs from the recording's."),
    rig: Optional[Path] = typer.Option(None, "--rig", help="Rig description, when the recording does not carry one."),
    quiet: bool = typer.Option(False, "--quiet", "-q", help="No progress and no table; errors only."),
    start_s: Optional[float] = typer.Option(None, "--from", metavar="S", help="Compare only the measured part "
                                            "from this time, s since the recording start (derived over the range)."),
    stop_s: Optional[float] = typer.Option(None, "--to", metavar="S", help="... up to this time, s since the "
                                           "recording start."),
) -> None:
    from rigpipe.cli.console import Steps, out_console
    from rigpipe.compare_api import compare

    with Steps(enabled=not (quiet or as_json)) as steps:
        steps.step("compare", total=1.0, unit="%")
        c = compare(rec_or_store, model, baseline=baseline, out=out, use_card_pair=use_card_pair,
                    spawn=spawn, rig=rig, start_s=start_s, stop_s=stop_s,
                    progress=(lambda frac, what: steps.update(frac, 1.0, what)) if steps.enabled else None)
    if as_json:
        sys.stdout.write(json.dumps(c.to_dict(), allow_nan=False) + "\n")
    elif not quiet:
        print_comparison(c, out_console())
    # every output is written by now: a failed tolerance is a result, not a crash
    code = c.verdict["exit_code"]
    if code:
        raise typer.Exit(code)


SHORT_METRIC = {"rms": "RMS", "p2p": "p-p", "kurtosis": "kurtosis", "crest": "crest"}


def _short_q(q: str) -> str:
    return {"loa_acc": "LOA acc.", "te": "TE", "axial_disp": "axial disp.", "axial_acc": "axial acc.",
            "axial_short": "axial short", "axial_long": "axial long"}.get(q, q.replace("acc:", "acc "))


def _short_m(m: str) -> str:
    if m in SHORT_METRIC:
        return SHORT_METRIC[m]
    if m.startswith("h") and "_" in m:
        k, what = m[1:].split("_", 1)
        return f"h{k} {'amp.' if what == 'amp' else 'f'}"
    return m


def print_comparison(c, console, *, metrics=("rms", "kurtosis", "h1_amp", "h2_amp", "h3_amp")) -> None:
    """The tables on the terminal (rich), compact: the full tables are in report.html and comparison.json."""
    from rich.markup import escape

    from rigpipe.cli.console import make_table, print_table
    from rigpipe.compare.table import display as disp, fmt, pct, rows_table, shown, verdict_summary, verdict_text

    op = c.operating_point
    where = (f"over a run-{op['direction']} {op['speed_min_rpm']:.0f}–{op['speed_max_rpm']:.0f} rpm"
             if op.get("direction") in ("up", "down") else f"at {op.get('pinion_speed_rpm', math.nan):.1f} rpm")
    console.print(f"[bold]{Path(c.recording).name}[/] vs model [bold]{c.model.get('name')}[/] {where}, "
                  f"{op.get('pinion_torque_Nm', math.nan):.1f} N·m pinion torque ({op.get('torque_source')})")
    for w in c.warnings:
        console.print(f"[yellow]warning:[/] {w}")

    def colour(v: str) -> str:
        return f"[red]{v}[/]" if v == "FAIL" else (f"[green]{v}[/]" if v == "pass" else v)

    if c.effects:
        rows = []
        for e in c.effects:
            if not shown(e, ("rms", "h1_amp")):
                continue
            u = "µm" if e.unit == "m" else e.unit
            mb, ma, sb, sa = (disp(v, e.unit)[0] for v in (e.measured_before, e.measured_after,
                                                           e.simulated_before, e.simulated_after))
            rows.append([_short_q(e.quantity), f"{_short_m(e.metric)} [{u}]",
                         f"{fmt(mb)} → {fmt(ma)}", pct(e.measured_change),
                         f"{fmt(sb)} → {fmt(sa)}", pct(e.simulated_change),
                         "—" if not math.isfinite(e.difference_pp) else f"{e.difference_pp:+.1f} pp",
                         colour(verdict_text(e.passed))])
        cols = ("quantity", "metric", "measured", "change", "simulated", "change ", "diff.", "verdict")
        print_table(console, make_table(cols, rows, right=cols[2:]),
                    title=f"Effect of the change: {Path(c.baseline.recording).name} → {Path(c.recording).name}")
    rows = []
    for r in c.rows:
        if not shown(r, metrics):
            continue
        mv, u = disp(r.measured, r.unit)
        sv, _ = disp(r.simulated, r.unit)
        rows.append([_short_q(r.quantity), _short_m(r.metric), u, fmt(mv), fmt(sv),
                     fmt(r.ratio, 3), pct(r.rel_diff), colour(verdict_text(r.passed))])
    cols = ("quantity", "metric", "unit", "measured", "simulated", "meas/sim", "rel. diff", "verdict")
    if rows or not c.runup_rows:          # a run-up has no steady metrics table
        print_table(console, make_table(cols, rows, right=cols[2:]), title="Measured vs simulated (same processing chain)")
    if c.runup_rows:                      # a run-up: resonances of the order cuts, measured vs simulated
        rows = []
        for r in c.runup_rows:
            mv, u = disp(r.measured, r.unit)
            sv, _ = disp(r.simulated, r.unit)
            rows.append([_short_q(r.quantity), r.metric.replace("_res", " res.").replace("_", " "), u, fmt(mv), fmt(sv),
                         pct(r.rel_diff), colour(verdict_text(r.passed))])
        cols = ("quantity", "metric", "unit", "measured", "simulated", "rel. diff", "verdict")
        sw = c.runup.get("sweep") or {}
        print_table(console, make_table(cols, rows, right=cols[2:]),
                    title=f"Run-up resonances, measured vs the model swept over the measured speed trace "
                          f"({sw.get('speed_min_rpm', math.nan):.0f}–{sw.get('speed_max_rpm', math.nan):.0f} rpm)")
    for what, why in c.not_compared:
        console.print(f"[dim]not compared:[/] {what}: {why}")
    if c.baseline is not None:
        judged = [r for r in c.baseline.rows if shown(r, ())]
        if judged:
            head, cells = rows_table(judged)
            rows = [list(row[:-1]) + [colour(row[-1])] for row in cells]
            print_table(console, make_table(head, rows, right=[h for h in head if h not in ("quantity", "metric")]),
                        title=f"Baseline {Path(c.baseline.recording).name}: measured vs simulated (judged rows)")
    v = c.verdict
    style = "bold red" if v["fail"] else "bold green"
    console.print(f"[{style}]{escape(verdict_summary(v))}[/] (full tables: report.html, comparison.json)")
    for f in v["failed"]:
        console.print(f"[red]FAIL[/] {escape(f)}")
    for k, p in c.outputs.items():
        console.print(f"[dim]{k}:[/] {p}")


def register(app: typer.Typer) -> None:
    app.command("compare", help=HELP, no_args_is_help=True)(compare_cmd)
