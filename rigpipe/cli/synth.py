"""``rigpipe synth``: the virtual rig. A thin layer over :func:`rigpipe.synth.synth`."""
from __future__ import annotations

import json
import sys
from pathlib import Path
from typing import Optional

import typer

HELP = """Turn a simulation into the recording a real rig would make (MCAP), with the
ground truth beside it (<out>.truth.parquet).

The recording holds encoder edge blocks (lines, 40 MHz counter, graduation
errors), accelerometers (sensitivity, noise, anti-alias filter), the eddy-current
probe, torque and speed, and the embedded rig description. Without --rig a
default rig for the card's gear pair is used. Faults (comma separated):
dropped_blocks, jitter, rollover, saturation.

Examples:

  rigpipe synth --model seed003_rig --duration 0.5 --out run.mcap

  rigpipe synth --model seed003_rig --rig recordings/seed003_modified.rig.toml --duration 0.5 --out mod.mcap

  rigpipe synth --model seed002_automotive --duration 0.3 --out f.mcap --faults dropped_blocks,jitter,rollover

  rigpipe synth --model seed003_rig --duration 1 --out run.mcap --can   # + run.blf, run.can.rig.toml

  rigpipe ingest run.mcap        # the round trip: derive TE / LOA from the virtual rig

Run-ups and run-downs (--ramp, --steps or --speed-trace instead of a constant speed): the
card's steady states over the profile's speed range (a speed sweep) played back along it
(quasi-static), so the resonance speeds of the recording are known: the sweep's peaks are
printed and written to the truth file.

  rigpipe synth --model seed003_rig --ramp 400:1300 --duration 2 --out runup.mcap

  rigpipe synth --model seed003_rig --ramp 1300:400 --duration 3 --out rundown.mcap

  rigpipe synth --model seed003_rig --steps 600,800,1000 --duration 1.5 --out steps.mcap

  rigpipe synth --model seed003_rig --speed-trace trace.csv --out trace.mcap   # CSV: time_s,rpm
"""


def synth_cmd(
    model: str = typer.Option(..., "--model", "-m", help="model card name or path"),
    rig: Optional[Path] = typer.Option(None, "--rig", help="rig description (sensors, gear pair, operating point)"),
    duration: Optional[float] = typer.Option(None, "--duration", help="recorded duration, s (steady speed, --ramp, "
                                             "--steps; a --speed-trace sets its own)"),
    out: Path = typer.Option(..., "--out", help="output recording (.mcap)"),
    faults: Optional[str] = typer.Option(None, "--faults", help="comma-separated faults to inject"),
    speed_rpm: Optional[float] = typer.Option(None, "--speed-rpm", help="override the pinion speed"),
    torque_Nm: Optional[float] = typer.Option(None, "--torque-Nm", help="override the pinion torque"),
    seed: int = typer.Option(0, "--seed", help="random seed (noise, graduation errors, counter start)"),
    ramp: Optional[str] = typer.Option(None, "--ramp", help="run-up or run-down N0:N1 (pinion rpm), linear over "
                                       "--duration"),
    steps: Optional[str] = typer.Option(None, "--steps", help="speed steps N1,N2,... (pinion rpm), each held for an "
                                        "equal share of --duration, 10 %% of it a linear transition"),
    speed_trace: Optional[Path] = typer.Option(None, "--speed-trace", help="measured speed trace: CSV with columns "
                                               "time_s and rpm (pinion), played as recorded"),
    can: bool = typer.Option(False, "--can", help="also write the encoders and torque as a CAN log (<out>.blf + rig)"),
    as_json: bool = typer.Option(False, "--json", help="one JSON object on stdout"),
    quiet: bool = typer.Option(False, "--quiet", "-q"),
):
    from rigpipe.errors import InputError
    from rigpipe.synth import SynthOptions, synth

    if out.suffix.lower() != ".mcap":
        raise InputError(f"--out {out}: the virtual rig writes MCAP (.mcap)")
    from rigpipe.cli.console import Steps

    profile = speed_profile(ramp, steps, speed_trace, duration, speed_rpm)
    if profile is None and duration is None:          # a usage mistake: error line + "try --help"
        raise typer.BadParameter("missing: the recorded duration, s (a --speed-trace sets its own)",
                                 param_hint="'--duration'")
    with Steps(enabled=not (as_json or quiet)) as st:
        st.step("simulating" if profile is None else f"simulating the sweep's steady states ({profile.source})")
        res = synth(model, rig, duration or 0.0, out, faults, pinion_speed_rpm=speed_rpm, pinion_torque_Nm=torque_Nm,
                    options=SynthOptions(seed=seed), can=can, progress=st.callback() if st.enabled else None,
                    speed_profile=profile)
    doc = {"can": {k: res.meta[k] for k in ("blf", "can_rig") if k in res.meta},
           "recording": str(res.path), "truth": str(res.truth_path), "blocks": res.counts, "faults": res.faults,
           "size_bytes": res.path.stat().st_size, "metrics": res.metrics}
    if "runup" in res.meta:
        ru = res.meta["runup"]
        doc["runup"] = {"profile": ru["profile"], "sweep_peaks": ru["peaks"],
                        "natural_frequencies_Hz": ru["natural_frequencies_Hz"]}
    if as_json:
        sys.stdout.write(json.dumps(doc) + "\n")
    elif not quiet:
        from rigpipe.cli.console import out_console

        c = out_console()
        c.print(f"wrote [bold]{res.path}[/bold] ({doc['size_bytes'] / 1e6:.2f} MB) and {res.truth_path.name}")
        c.print("blocks: " + ", ".join(f"{k} {v}" for k, v in res.counts.items()))
        if can:
            c.print(f"CAN log {res.meta['blf']} with rig description {res.meta['can_rig']}")
        c.print(f"model: RMS LOA acceleration {res.metrics['loa_acc_rms_m_s2']:.3g} m/s², "
                f"RMS DTE {res.metrics['dte_rms_m'] * 1e6:.3g} µm")
        if "runup" in doc:
            from rigpipe.cli.console import make_table, print_table

            rows = [[p["output"], f"{p['speed_rpm']:.0f}", f"{p['mesh_frequency_Hz']:.1f}",
                     "-" if p.get("near_mode_Hz") is None else f"{p['near_mode_Hz']:.1f}",
                     "-" if p.get("harmonic") is None else str(p["harmonic"])] for p in doc["runup"]["sweep_peaks"]]
            cols = ("output", "rpm", "mesh Hz", "mode Hz", "harmonic")
            print_table(c, make_table(cols, rows, right=cols[1:]),
                        title="the model's resonance peaks over the profile (RMS against speed, as `sim sweep`)")


def speed_profile(ramp: str | None, steps: str | None, trace: Path | None, duration: float | None,
                  speed_rpm: float | None):
    """The SpeedProfile the options ask for (None: a steady speed); one-line InputErrors."""
    from rigpipe.dynamics.runup_sim import SpeedProfile
    from rigpipe.errors import InputError

    given = [n for n, v in (("--ramp", ramp), ("--steps", steps), ("--speed-trace", trace)) if v is not None]
    if len(given) > 1:
        raise InputError(f"{' and '.join(given)}: give one speed profile")
    if given and speed_rpm is not None:
        raise InputError(f"--speed-rpm and {given[0]}: a profile sets the speed; give one of them")
    if trace is not None:
        return SpeedProfile.from_csv(trace)
    if given and duration is None:
        raise InputError(f"{given[0]}: needs --duration (s)")

    def numbers(text: str, sep: str, opt: str) -> list[float]:
        try:
            return [float(v) for v in text.split(sep) if v.strip()]
        except ValueError:
            raise InputError(f"{opt} {text!r}: not numbers separated by {sep!r} (rpm)") from None

    if ramp is not None:
        v = numbers(ramp, ":", "--ramp")
        if len(v) != 2:
            raise InputError(f"--ramp {ramp!r}: give N0:N1, the start and end pinion speeds in rpm")
        return SpeedProfile.ramp(v[0], v[1], float(duration))
    if steps is not None:
        return SpeedProfile.steps(numbers(steps, ",", "--steps"), float(duration))
    return None


def register(app: typer.Typer) -> None:
    app.command("synth", help=HELP)(synth_cmd)
