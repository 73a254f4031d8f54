"""``rigpipe campaign``: a thin layer over :func:`rigpipe.campaign.run`."""
from __future__ import annotations

import json
import sys
from pathlib import Path
from typing import List, Optional

import typer

HELP = """Ingest and derive many recordings, one store each, and put them in
one table.

INPUTS are recordings, globs ('runs/*.mcap', quoted so the shell leaves
them) and campaign TOML files that list recordings with their test
conditions (variant, speed_rpm, torque_Nm and any other tag; see
docs/campaigns.md and schemas/campaign.schema.json). Each recording goes
into its own store (<name>.rigpipe beside it, or inside --out DIR). A
store that is up to date (same input SHA-256, rig description, rigpipe
version, derive done) is skipped, so a rerun after an interruption
finishes the rest. A recording that fails is reported on one line and
the others go on.

Writes campaign.parquet and campaign.csv (a row per recording and per
speed bin of a run-up: conditions, metrics, mesh-harmonic amplitudes,
noise floors, SNR, store and hashes) and campaign.html (trends against
speed and torque; with --baseline the effect of each variant with a
95 % interval from repeated runs; with --model the card's values beside
them) into --out, else beside the campaign TOML, else the current folder.

Exit codes: 0 all recordings ok, 2 a recording (or the command line) had
an input error, 1 a recording failed with an internal error.

Examples:

  rigpipe campaign campaign.toml --baseline unmodified

  rigpipe campaign 'runs/*.mcap' --out results --workers 4

  rigpipe campaign campaign.toml --model seed003_rig -b unmodified

  rigpipe campaign campaign.toml --scheduler tcp://10.0.0.5:8786

  rigpipe campaign campaign.toml --json | jq '.recordings[]'
"""


def campaign_cmd(
    inputs: List[str] = typer.Argument(..., help="Recordings, quoted globs, or campaign .toml files."),
    out: Optional[Path] = typer.Option(None, "--out", "-o", help="Folder for the stores (names made unique), the "
                                       "table and the report. Default: stores beside the recordings, table and "
                                       "report beside the campaign TOML (else here)."),
    workers: Optional[int] = typer.Option(None, "--workers", "-w", min=1, help="Local worker processes (default: "
                                          "one per core; 1 runs everything in this process)."),
    scheduler: Optional[str] = typer.Option(None, "--scheduler", help="Run on a dask distributed cluster at this "
                                            "scheduler address (tcp://host:8786) instead of local processes."),
    baseline: Optional[str] = typer.Option(None, "--baseline", "-b", help="Variant the others are compared with "
                                           "(default: [campaign] baseline of the TOML)."),
    model: Optional[str] = typer.Option(None, "--model", "-m", help="Model card (name or path): its RMS and mesh "
                                        "orders at each recording's measured speed and torque, and its effect."),
    use_card_pair: bool = typer.Option(False, "--use-card-pair", help="With --model: simulate the card's gear pair "
                                       "where it differs from a recording's."),
    force: bool = typer.Option(False, "--force", help="Rebuild every store, even when up to date."),
    no_report: bool = typer.Option(False, "--no-report", help="Write the table only, no campaign.html."),
    quiet: bool = typer.Option(False, "--quiet", "-q", help="Print errors only."),
    as_json: bool = typer.Option(False, "--json", help="One JSON object on stdout: recordings, outputs, effects."),
) -> None:
    from rigpipe.campaign import run
    from rigpipe.cli.console import err_console

    err = err_console(quiet=False)
    with _Bar(enabled=not (quiet or as_json), console=err) as bar:
        res = run(inputs, out=out, workers=workers, scheduler=scheduler, baseline=baseline, model=model,
                  use_card_pair=use_card_pair, force=force, report=not no_report, progress=bar.update,
                  status=bar.status)
    for o in res.outcomes:                      # one line per failure, always (stderr)
        if o.status == "failed":
            print(f"error: {o.input}: {o.error} ({o.error_class}, exit {o.exit_code})", file=sys.stderr)
    if as_json:
        from rigpipe.derive import _finite

        doc = {"recordings": [{**o.as_dict(), "variant": e.variant, "tags": e.tags}
                              for o, e in zip(res.outcomes, res.campaign.entries)],
               "outputs": res.outputs, "rewritten": res.rewritten, "effects": res.effects,
               "model_errors": res.model_errors, "timings": res.timings, "exit_code": res.exit_code}
        print(json.dumps(_finite(doc), default=str, allow_nan=False))
    elif not quiet:
        _print_summary(res)
    raise typer.Exit(res.exit_code)


def _print_summary(res) -> None:
    from rigpipe.cli.console import make_table, out_console, print_table

    con = out_console()
    t = res.table
    rows = []
    for o, e in zip(res.outcomes, res.campaign.entries):
        r = t[(t["store"] == o.store) & (t["row_kind"] == "recording")]
        te = r["te_m_rms"].iloc[0] if "te_m_rms" in r and len(r) else None
        rpm = r["measured_speed_rpm"].iloc[0] if "measured_speed_rpm" in r and len(r) else None
        rows.append([Path(o.input).name, e.variant or "-", "-" if rpm is None or rpm != rpm else f"{rpm:.1f}",
                     "-" if te is None or te != te else f"{te * 1e6:.4g}", o.status, f"{o.seconds:.2f}", o.store])
    cols = ("recording", "variant", "speed rpm", "TE RMS µm", "status", "s", "store")
    print_table(con, make_table(cols, rows, right=("speed rpm", "TE RMS µm", "s"), wrap=("store",)),
                title=f"campaign: {len(res.outcomes)} recordings, "
                      f"{sum(o.status == 'ok' for o in res.outcomes)} processed, "
                      f"{sum(o.status == 'skipped' for o in res.outcomes)} up to date, "
                      f"{sum(o.status == 'failed' for o in res.outcomes)} failed")
    eff = [e for e in res.effects if e["metric"].endswith("_rms")]
    if eff:
        erows = []
        for e in eff:
            ci = ("unknown" if e["ci95_low"] is None else
                  f"{100 * e['ci95_low'] / e['mean_baseline']:+.1f} to {100 * e['ci95_high'] / e['mean_baseline']:+.1f}")
            mr = e.get("model_relative")
            erows.append([e["variant"], e["condition"], e["metric"][: -len("_rms")], f"{100 * e['relative']:+.1f}",
                          ci, f"{e['n_variant']}/{e['n_baseline']}", "-" if mr is None else f"{100 * mr:+.1f}"])
        ecols = ["variant", "condition", "signal", "RMS %", "95% CI %", "runs", "model %"]
        if all(e.get("model_relative") is None for e in eff):
            ecols.pop()
            erows = [r[:-1] for r in erows]
        print_table(con, make_table(ecols, erows, right=("RMS %", "runs") + (("model %",) if "model %" in ecols else ()),
                                    wrap=("condition",)),
                    title=f"RMS change against {res.effects[0]['baseline']} (difference of means, Welch t 95 % "
                          "interval; unknown with one run)")
    for s, why in res.model_errors.items():
        con.print(f"model not compared for {s}: {why}", markup=False)
    con.print("wrote:" if res.rewritten else "up to date (unchanged):", markup=False)
    for p in res.outputs.values():
        con.print(f"  {p}", markup=False)


class _Bar:
    """One rich bar for the campaign on stderr (a terminal only; not with --quiet/--json): the
    recordings done of the total, then the model runs; above it one line per recording as it is
    found up to date, finished or failed."""

    def __init__(self, enabled: bool, console):
        self.enabled, self.console, self._p, self._task, self._phase = enabled, console, None, None, None

    def __enter__(self):
        if self.enabled and self.console.is_terminal:
            from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn

            self._p = Progress(TextColumn("{task.description}"), BarColumn(), MofNCompleteColumn(),
                               TimeElapsedColumn(), console=self.console, transient=True)
            self._p.start()
        return self

    def update(self, phase: str, done: int, total: int) -> None:
        if self._p is None:
            return
        if phase != self._phase:
            if self._task is not None:
                self._p.remove_task(self._task)
            self._task = self._p.add_task(f"campaign: {phase}", total=total)
            self._phase = phase
        self._p.update(self._task, completed=done, total=total)

    def status(self, index: int, recording: str, what: str) -> None:
        """A line above the bar per recording: up to date, stored (seen from the store), ok, failed."""
        if self._p is None or what == "ok":          # "done" already said it
            return
        word = {"skipped": "[dim]up to date[/]", "done": "[green]done[/]", "failed": "[red]failed[/]"}.get(what, what)
        from rich.markup import escape

        self._p.console.print(f"{word} {escape(Path(recording).name)}", soft_wrap=True)

    def __exit__(self, *exc):
        if self._p is not None:
            self._p.stop()


def register(app: typer.Typer) -> None:
    app.command("campaign", help=HELP)(campaign_cmd)
