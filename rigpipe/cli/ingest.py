"""``rigpipe ingest`` and ``rigpipe info``: thin layers over
:func:`rigpipe.ingest_api.ingest` and :func:`rigpipe.io.mcap_reader.mcap_info`."""
from __future__ import annotations

import json
import sys
from pathlib import Path
from typing import Optional

import typer

from rigpipe.viz.rrd_plan import RRD_HELP, RRD_WINDOW_HELP

INGEST_HELP = """Decode a recording, clean it and write a channel store (one Parquet file per sensor).

The rig description travels inside the recording (attachment rig.toml); --rig overrides it.
The store is written beside the recording (or --out): run.mcap -> run.rigpipe/, another
file keeps its name, run.blf -> run.blf.rigpipe/. Re-running on the same input gives the same
store and completes the stages a kill or a full disk left undone; --force rebuilds.

Examples:

  rigpipe ingest recordings/demo.mcap

  rigpipe ingest run.mcap --rig rig.toml --out /data/run.rigpipe --force

  rigpipe ingest damaged.mcap --salvage          # keep what precedes a truncation

  rigpipe ingest run.mcap --json | jq .channels  # machine-readable summary

  rigpipe ingest run.mcap --spawn                # open the Rerun viewer on <store>/recording.rrd

  rigpipe ingest long.mcap --rrd-window 600:605 --rrd-window 3590:3595   # full rate there

  rigpipe ingest run.mcap --rrd full             # every sample in recording.rrd (large)

recording.rrd of a record longer than 12 s holds, by default, the metrics over time, a min/max
envelope of every signal over the whole record and full-rate windows at the start, the middle
and the end (see docs/long-recordings.md); a shorter record is kept at full rate.
"""

INFO_HELP = """Show what an MCAP file holds: topics, schemas, message counts, time span, attachments
and metadata. Read from the summary section; messages are never decoded.

Examples:

  rigpipe info recordings/demo.mcap

  rigpipe info run.mcap --json
"""


def _fmt_rate(x) -> str:
    if x is None:
        return "-"
    return f"{x / 1e3:.4g}k" if x >= 1e3 else f"{x:.4g}"


def ingest_cmd(
    recording: Path = typer.Argument(..., help="Recording file (.mcap)."),
    rig: Optional[Path] = typer.Option(None, "--rig", help="Rig description (TOML) overriding the embedded rig.toml."),
    out: Optional[Path] = typer.Option(None, "--out", help="Store folder (default: run.mcap -> run.rigpipe, "
                                       "run.blf -> run.blf.rigpipe beside the input)."),
    force: bool = typer.Option(False, "--force", help="Rebuild the store even if it is up to date."),
    salvage: bool = typer.Option(False, "--salvage", help="Keep what was recovered from a truncated or damaged file."),
    time: Optional[str] = typer.Option(None, "--time", help="Clock of ROS 2 messages: header (default), log or publish."),
    derive: bool = typer.Option(True, "--derive/--no-derive",
                                help="Run the measurement chain (TE, LOA acceleration) after storing."),
    quiet: bool = typer.Option(False, "--quiet", "-q", help="No progress bar, table or warnings."),
    as_json: bool = typer.Option(False, "--json", help="Print one JSON object (store path, channels, warnings)."),
    spawn: bool = typer.Option(False, "--spawn", help="Open the Rerun viewer on the store's recording.rrd "
                               "(written by the derive step)."),
    rrd: Optional[str] = typer.Option(None, "--rrd", metavar="MODE",
                                      help=RRD_HELP),
    rrd_window: Optional[list[str]] = typer.Option(None, "--rrd-window", metavar="START:END",
                                                   help=RRD_WINDOW_HELP),
    workers: Optional[int] = typer.Option(None, "--workers", min=1, help="Processes for derive's blocks "
                                          "(default: one per core, at most 2; 1: in this process)."),
    scheduler: Optional[str] = typer.Option(None, "--scheduler", metavar="ADDR", help="Run derive's blocks on a "
                                            "dask cluster (scheduler address, e.g. tcp://host:8786)."),
) -> None:
    from rigpipe.cli.console import Steps
    from rigpipe.cli.derive import default_workers
    from rigpipe.ingest_api import ingest

    with Steps(enabled=not (quiet or as_json)) as steps:
        store = ingest(recording, rig=rig, out=out, force=force, salvage=salvage, quiet=quiet or as_json,
                       progress=ingest_progress(steps, recording, derive) if steps.enabled else None,
                       time_source=time, derive=derive, rrd=rrd, rrd_windows=rrd_window or None,
                       workers=default_workers(workers), scheduler=scheduler)
    if spawn:
        from rigpipe.errors import InputError
        from rigpipe.viz import rerun_log

        rrd = store.file("recording.rrd")
        if not rrd.exists():
            why = (store.manifest.get("derived") or {}).get("error") or ("--no-derive" if not derive else "not derived")
            raise InputError(f"{rrd}: no recording to open with --spawn ({why}); the derive step writes it")
        rerun_log.spawn_viewer(rrd)
    m = store.manifest
    if as_json:
        gaps = (m.get("derived") or {}).get("gaps") or {}
        gl = []
        if gaps.get("count"):
            from rigpipe.derive import gap_line

            gl = [gap_line(gaps)]
        from rigpipe.runup import load as load_runup

        print(json.dumps({"store": str(store.path), "input": m["input"], "channels": store.summary_rows(),
                          "warnings": m["reader"]["warnings"] + gl, "unknown_topics": m["reader"]["unknown"],
                          "gaps": gaps or None, "runup": load_runup(store)[0]}, default=str))
        return
    if quiet:
        return
    from rich import box

    from rigpipe.cli.console import err_console, make_table, out_console, print_table

    short = {"encoder_edges": "edges", "encoder_position": "angle", "accelerometer": "accel",
             "displacement": "disp", "torque": "torque", "speed": "speed", "scalar": "scalar"}
    rows = []
    for r in store.summary_rows():
        dropped = str(r.get("dropped_blocks") or 0)
        if r.get("missing_edges"):
            dropped += f"+{r['missing_edges']}e"
        back = r.get("rollovers_backward") or 0       # position counters turning backwards: "+fwd/-back"
        roll = f"+{r['rollovers_forward']}/-{back}" if back else str(r["rollovers_unwrapped"])
        rows.append([r["channel"], short.get(r["kind"], r["kind"]), r["unit"] or "-", f"{r['samples']:,}",
                     f"{r['duration_s']:.3f}", _fmt_rate(r["measured_rate_hz"]), str(r["gaps"]),
                     str(r["duplicates_removed"]), str(r["out_of_order_fixed"]), roll,
                     str(r["nan_flagged"]), str(r["saturated_flagged"]), dropped])
    cols = ("channel", "kind", "unit", "samples", "span s", "rate Hz", "gaps", "dup", "ooo", "roll", "nan", "sat",
            "drop")
    con = out_console()
    print_table(con, make_table(cols, rows, right=cols[3:], box=box.SIMPLE_HEAD, pad_edge=False, padding=(0, 0)),
                title=str(store.path))
    from rigpipe.cli.console import print_resonances
    from rigpipe.runup import load as load_runup

    print_resonances(con, load_runup(store)[0])          # a run-up: resonances of the order cuts
    unk = m["reader"]["unknown"]
    if unk:
        err_console().print("[yellow]skipped unmapped topics:[/] " + ", ".join(f"{k} ({v})" for k, v in unk.items()))


def ingest_progress(steps, recording: Path, derive: bool = True):
    """``rigpipe.ingest_api.ingest``'s progress(stage, done, total) shown as :class:`Steps`."""
    from rigpipe.cli.derive import LOADING

    name = Path(recording).name
    labels = {"read": (f"reading {name}", "bytes"), "write": ("cleaning and writing channels", "channels")}
    current = [None]

    def cb(stage: str, done: int, total: int) -> None:
        if stage != current[0]:
            current[0] = stage
            if stage in labels:
                steps.step(labels[stage][0], total=total or None, unit=labels[stage][1])
            elif stage.startswith("derive:"):
                steps.step(f"deriving: {stage.split(':', 1)[1]}")
            elif stage == "rerun":
                steps.step("writing recording.rrd")
            else:
                steps.step(stage)
        if total:
            steps.update(done, total)
        if stage == "write" and derive and total and done >= total:
            steps.step(LOADING)  # derive's imports come next, inside ingest
            current[0] = None

    return cb


def info_cmd(
    recording: Path = typer.Argument(..., help="MCAP file."),
    as_json: bool = typer.Option(False, "--json", help="Print one JSON object."),
    quiet: bool = typer.Option(False, "--quiet", "-q", help="Print nothing; the exit code says whether the "
                               "file could be read (0) or not (2)."),
) -> None:
    from rigpipe.io.mcap_reader import mcap_info

    info = mcap_info(recording)
    if as_json:
        print(json.dumps(info))
        return
    if quiet:
        return
    from rigpipe.cli.console import err_console, make_table, out_console, print_table

    con = out_console()
    span = info["time_span_ns"]
    dur = "" if span is None else f", {(span[1] - span[0]) * 1e-9:.3f} s from {span[0]} ns"
    con.print(f"[bold]{info['path']}[/]  {info['size_bytes']:,} bytes, {info['message_count']:,} messages{dur}, "
              f"{info['chunks']['count']} chunks {info['chunks']['compression'] or ''}  "
              f"(library {info['library']!r}, from {info['source']})")
    rows = []
    for c in info["channels"]:
        sch = f"{c['schema_name']} ({c['schema_encoding']})" if c["schema_name"] else "-"
        rows.append([str(c["id"]), c["topic"], c["message_encoding"], sch, f"{c['message_count']:,}",
                     json.dumps(c["metadata"]) if c["metadata"] else ""])
    print_table(con, make_table(("id", "topic", "encoding", "schema", "messages", "metadata"), rows,
                                wrap=("metadata",), right=("id", "messages"), key="topic"),
                title="channels")
    if info["attachments"]:
        con.print("attachments: " + ", ".join(f"{a['name']} ({a['media_type']}, {a['size_bytes']} B)"
                                              for a in info["attachments"]))
    if info["metadata"]:
        con.print("metadata: " + ", ".join(f"{m['name']} {json.dumps(m['metadata'])}" for m in info["metadata"]))
    err = err_console()
    for w in info["warnings"]:
        err.print(f"[yellow]warning:[/] {w}", soft_wrap=True)


def register(app: typer.Typer) -> None:
    app.command("ingest", help=INGEST_HELP)(ingest_cmd)
    app.command("info", help=INFO_HELP)(info_cmd)
