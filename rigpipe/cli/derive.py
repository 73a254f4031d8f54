"""``rigpipe derive STORE``: a thin layer over :func:`rigpipe.derive.derive_store`."""
from __future__ import annotations

import json
import sys
from pathlib import Path
from typing import Optional

import typer

from rigpipe.viz.rrd_plan import RRD_HELP, RRD_WINDOW_HELP

DERIVE_HELP = """Derive TE, line-of-action acceleration, axial displacement, metrics and spectra of a store.

Re-runs the measurement chain of `rigpipe ingest` with other settings and rewrites
derived.parquet, metrics.json, spectra.parquet and recording.rrd inside the store. The
chain (rates, filters, cut-off, windows) is recorded in the manifest so that `compare`
applies exactly the same processing to a simulation.

Defaults: 3 mesh harmonics; grid of 20 samples per period of the 3rd harmonic; zero-phase
FIR low-pass at 3.5 x the mesh frequency; graduation correction on; flat-top amplitude
spectrum and Hann Welch PSD at a tenth of the slowest shaft frequency.

Examples:

  rigpipe derive recordings/demo.rigpipe

  rigpipe derive run.rigpipe --harmonics 5            # wider band: more noise (f_co^2.5)

  rigpipe derive run.rigpipe --cutoff-hz 2000 --method savgol

  rigpipe derive runup.rigpipe --unsteady bin         # speed-binned RMS for a run-up

  rigpipe derive run.rigpipe --json | jq .signals.loa_acceleration_m_s2.rms

  rigpipe derive run.rigpipe --spawn                  # open the Rerun viewer

  rigpipe derive long.rigpipe --from 600 --to 900     # only 10-15 min after the start

  rigpipe derive long.rigpipe --workers 2             # blocks on two local processes

Long records are derived block by block (memory does not grow with the length): see
docs/block-derive.md. trends.parquet holds the metrics over time (one row per second).
"""


LOADING = "loading the measurement chain (scipy, rerun)"


def derive_cmd(
    store: Path = typer.Argument(..., help="Store folder (<stem>.rigpipe) written by `rigpipe ingest`."),
    harmonics: Optional[int] = typer.Option(None, "--harmonics", help="Mesh harmonics analysed (default 3)."),
    cutoff_hz: Optional[float] = typer.Option(None, "--cutoff-hz", help="Band limit, Hz (default (N+0.5) x mesh)."),
    rate_hz: Optional[float] = typer.Option(None, "--rate-hz", help="Grid rate, Hz (default 20 samples/period of harmonic N)."),
    method: Optional[str] = typer.Option(None, "--method", help="Differentiation: fir (default), butter, savgol, spectral."),
    resolution_hz: Optional[float] = typer.Option(None, "--resolution-hz", help="Spectrum bin spacing, Hz."),
    no_graduation: bool = typer.Option(False, "--no-graduation-correction", help="Do not correct encoder line errors."),
    unsteady: str = typer.Option("error", "--unsteady", help="error (default) or bin: speed-binned metrics for run-ups."),
    reduced: bool = typer.Option(False, "--reduced", help="Encoders too slow for the mesh: speeds, TE, LOA below 0.8 x their Nyquist."),
    start_s: Optional[float] = typer.Option(
        None, "--from", help="Analyse from this time, s since the recording start (e.g. after the run-in).",
        metavar="S"),
    stop_s: Optional[float] = typer.Option(
        None, "--to", help="Analyse up to this time, s since the recording start.", metavar="S"),
    workers: Optional[int] = typer.Option(
        None, "--workers", min=1, help="Processes for the blocks of a long record (default: one per core, at most 2; "
        "1: in this process)."),
    scheduler: Optional[str] = typer.Option(
        None, "--scheduler", help="Run the blocks on a dask cluster instead (scheduler address, "
        "e.g. tcp://host:8786).", metavar="ADDR"),
    trend_s: Optional[float] = typer.Option(
        None, "--trend-interval", help="Length of one row of trends.parquet, s (default 1).", metavar="S"),
    spawn: bool = typer.Option(False, "--spawn", help="Open the Rerun viewer on recording.rrd."),
    quiet: bool = typer.Option(False, "--quiet", "-q", help="Print nothing."),
    as_json: bool = typer.Option(False, "--json", help="Print metrics.json as one JSON object."),
    rrd: Optional[str] = typer.Option(None, "--rrd", metavar="MODE", help=RRD_HELP),
    rrd_window: Optional[list[str]] = typer.Option(None, "--rrd-window", metavar="START:END", help=RRD_WINDOW_HELP),
) -> None:
    from rigpipe.cli.console import Steps
    from rigpipe.viz.rrd_plan import check_options, plan

    check_options(rrd, rrd_window)
    if store.is_dir():                                  # writable before the chain runs (a clear error, not after)
        from rigpipe.fsutil import prepare_output

        prepare_output(store / "derived.parquet")
        if rrd_window and (store / "manifest.json").exists():     # past the record's end: before deriving
            from rigpipe.store import Store

            plan(Store.open(store), rrd, rrd_window)
    settings = dict(harmonics=harmonics, cutoff_hz=cutoff_hz, rate_hz=rate_hz, method=method,
                    resolution_hz=resolution_hz, graduation_correction=False if no_graduation else None,
                    reduced=True if reduced else None, trend_interval_s=trend_s)
    with Steps(enabled=not (quiet or as_json)) as steps:
        steps.step(LOADING)  # seconds on a cold start (scipy.signal, rerun): see rigpipe.cli
        from rigpipe.derive import _finite, derive_store, gap_line
        from rigpipe.viz.rerun_log import write_recording

        res = derive_store(store, unsteady=unsteady, progress=steps.callback("deriving: ") if steps.enabled else None,
                           start_s=start_s, stop_s=stop_s, workers=default_workers(workers), scheduler=scheduler,
                           **settings)
        steps.step("writing recording.rrd")
        write_recording(store, res, spawn=spawn, rrd=rrd, windows=rrd_window or None)
    if as_json:
        print(json.dumps(_finite(res.metrics), default=str, allow_nan=False))
        return
    if quiet:
        return
    from rigpipe.cli.console import err_console, make_table, out_console, print_table

    m = res.metrics
    rows = []
    for name, s in m["signals"].items():
        nf = s.get("noise_floor") or {}
        floor = max([v for v in nf.values() if v is not None], default=float("nan"))
        h1 = next((h["amplitude"] for h in s.get("harmonics", []) if h["harmonic"] == 1 and h["shaft"] == ""), None)
        rows.append([name, f"{s['rms']:.4g}", f"{s['peak_to_peak']:.4g}", f"{s['kurtosis']:.3f}",
                     f"{s['crest_factor']:.3f}", f"{floor:.3g}", f"{s.get('snr_db', float('nan')):.1f}",
                     "-" if h1 is None else f"{h1:.4g}"])
    cols = ("signal", "RMS", "p-p", "kurtosis", "crest", "noise floor", "SNR dB", "h1 amplitude")
    print_table(out_console(), make_table(cols, rows, right=cols[1:]),
                title=f"{store}: mesh {m['mesh_frequency_hz']:.2f} Hz, grid {m['grid_rate_hz']:.0f} Hz, "
                      f"cut-off {m['cutoff_hz']:.1f} Hz")
    if m.get("runup"):                       # a run-up / run-down: resonances of the order cuts
        from rigpipe.cli.console import print_resonances

        print_resonances(out_console(), m["runup"])
    gl = gap_line(m["gaps"]) if (m.get("gaps") or {}).get("count") else None
    if gl:
        out_console().print(f"[yellow]gaps[/] {gl}", soft_wrap=True)
    err = err_console()
    for k, v in res.not_derived.items():
        err.print(f"[yellow]not derived[/] {k}: {v}", soft_wrap=True)
    for n in res.notes:
        if n != gl:
            err.print(f"[dim]note[/] {n}", soft_wrap=True)


def default_workers(workers: int | None) -> int:
    """``--workers`` or the default: one process per core, at most 2 (derive's blocks are
    memory-heavy; two keep a laptop responsive); 1 on a one-core machine."""
    import os

    return int(workers) if workers else max(1, min(2, os.cpu_count() or 1))


def register(app: typer.Typer) -> None:
    app.command("derive", help=DERIVE_HELP)(derive_cmd)
