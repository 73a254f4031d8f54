"""Write a small synthetic test campaign and its ``campaign.toml``: two variants × three speeds.

Two kinds (``--kind``):

- ``known`` (default, seconds): seed 003's pair turning at constant speed with a prescribed
  transmission error, recorded by two 18,000-line encoders on a 40 MHz counter, a LOA
  accelerometer and a torque channel (:class:`rigpipe.signal.testsignals.KnownMotion`: TE =
  Σ A_k sin(2π k f_m t + φ_k) + runout). The variants differ in the mesh-harmonic amplitudes:
  ``baseline`` A = (3.0, 1.0, 0.4) µm, ``relief`` A = (2.2, 1.0, 0.4) µm (a tip relief lowering the
  first mesh order), so the truth of every effect is known in closed form. ``--repeats N`` records
  each condition N times with the first-order amplitude moved by +2 % per repeat (a rig's
  run-to-run scatter, known exactly).
- ``physics`` (minutes): the virtual rig (:func:`rigpipe.synth.synth`, model card ``seed003_rig``)
  with the unmodified pair and with seed 003's flank modification (``scripts/make_recordings.py``
  MODIFICATION), at the three speeds. When ``rigpipe.synth`` can make a run-up (a speed profile)
  one run-up of the unmodified pair is added; it cannot yet (see docs/campaigns.md).

Every recording starts at a realistic epoch device time (1.7e18 ns).

Run: ``python scripts/make_campaign.py --out campaign_demo [--kind known|physics] [--repeats 2]``,
then ``rigpipe campaign campaign_demo/campaign.toml --baseline baseline``.
"""
from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

T0_NS = 1_700_000_000_000_000_000
G0 = 9.80665
COUNTER_HZ = 40e6
LINES = 18000
ACC_RATE = 51200.0
TORQUE_RATE = 1000.0
#: variant -> TE amplitudes at mesh orders 1, 2, 3 (m)
VARIANTS = {"baseline": (3.0e-6, 1.0e-6, 0.4e-6), "relief": (2.2e-6, 1.0e-6, 0.4e-6)}
SPEEDS_RPM = (730.0, 1010.0, 1290.0)        # not round: nothing tuned to them
TORQUE_NM = 2139.7                          # pinion torque of seed 003 (865 N·m on the gear)
#: run-to-run scatter of the first-order amplitude: + this fraction per repeat
REPEAT_STEP = 0.02

def _demo_module():
    import importlib.util

    spec = importlib.util.spec_from_file_location("make_demo_recording", ROOT / "scripts" / "make_demo_recording.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def rig_toml(rpm: float, torque_Nm: float) -> str:
    """The demo rig (scripts/make_demo_recording.py: seed 003's pair, two 18,000-line encoders on a
    40 MHz 32-bit counter, the LOA accelerometer) at this operating point, plus a torque channel."""
    import re

    demo = _demo_module().RIG_TOML
    text = demo[: demo.index('[[sensors]]\nname = "acc_axial"')]
    text = re.sub(r"\[operating_point\][^\[]*", f"[operating_point]\npinion_speed_rpm = {float(rpm)!r}\n"
                  f"pinion_torque_Nm = {float(torque_Nm)!r}\ndriving = \"pinion\"\n\n", text, count=1)
    return text + ('[[sensors]]\nname = "torque_pinion"\nkind = "torque"\nshaft = "pinion"\n'
                   'topic = "/rig/torque/pinion"\ncalibration = { unit = "Nm" }\n')


def known_motion(rpm: float, amplitudes_m=VARIANTS["baseline"]):
    """The motion of a ``known`` recording (base radii of seed 003's pair, ISO 21771)."""
    from rigpipe.derive import base_radii
    from rigpipe.rig import parse_rig
    from rigpipe.signal.testsignals import KnownMotion

    rig = parse_rig(rig_toml(rpm, TORQUE_NM), "campaign rig")
    return KnownMotion(rb=base_radii(rig.gear_pair), pinion_rpm=float(rpm), amplitudes_m=tuple(amplitudes_m),
                       runout_m=1e-6)


def write_known(path: str | Path, rpm: float, amplitudes_m=VARIANTS["baseline"], *, torque_Nm: float = TORQUE_NM,
                duration_s: float = 0.08, seed: int = 0, acc_noise_m_s2: float = 0.05,
                torque_noise_Nm: float = 2.0) -> Path:
    """One ``known`` recording (module docstring) at ``rpm`` with TE amplitudes ``amplitudes_m``."""
    from rigpipe.io.mcap_writer import RecordingWriter

    m = known_motion(rpm, amplitudes_m)
    rng = np.random.default_rng(seed)
    edges = m.edges(duration_s, lines=LINES, counter_clock_hz=COUNTER_HZ)
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    rig = rig_toml(rpm, torque_Nm)
    with RecordingWriter(path, rig, metadata={"generator": "scripts/make_campaign.py", "pinion_speed_rpm": rpm,
                                              "te_amplitudes_m": list(amplitudes_m), "seed": seed}) as w:
        for shaft, (tick, _j) in edges.items():
            start = int(rng.integers(0, 1 << 30))
            w.edge_stream(f"/rig/encoder/{shaft}", T0_NS + int(round(tick[0] * 1e9 / COUNTER_HZ)), COUNTER_HZ,
                          tick + start, counter_range=1 << 32)
        ts = np.arange(int(duration_s * ACC_RATE)) / ACC_RATE
        acc = m.loa(ts) + acc_noise_m_s2 * rng.standard_normal(ts.size)
        w.sampled_stream("/rig/acc/loa", T0_NS, ACC_RATE, (acc / G0 * 0.1).astype(np.float32), "V")
        tt = np.arange(int(duration_s * TORQUE_RATE)) / TORQUE_RATE
        w.sampled_stream("/rig/torque/pinion", T0_NS, TORQUE_RATE,
                         (torque_Nm + torque_noise_Nm * rng.standard_normal(tt.size)).astype(np.float32), "Nm")
    return path


def write_ramp(path: str | Path, rpm_from: float, rpm_to: float, *, duration_s: float = 0.3,
               amplitudes_m=VARIANTS["baseline"], torque_Nm: float = TORQUE_NM, seed: int = 0) -> Path:
    """A kinematic run-up (or run-down): the pinion speed changes linearly from ``rpm_from`` to
    ``rpm_to`` over the record, φ_p(t) = Ω₀ t + ½ α t², with a TE of the given mesh-order amplitudes
    in the mesh phase z_p φ_p (so each order tracks the speed), carried by the gear:
    φ_g = (R_bp φ_p − TE) / R_bg (seed 003 sign convention, as KnownMotion). No resonance: the
    amplitudes do not depend on the speed."""
    from rigpipe.io.mcap_writer import RecordingWriter
    from rigpipe.signal.encoder import simulate_edges

    m = known_motion(rpm_from, amplitudes_m)
    rbp, rbg = m.rb
    zp = m.teeth[0]
    w0 = rpm_from * 2 * math.pi / 60
    al = (rpm_to - rpm_from) * 2 * math.pi / 60 / duration_s

    def phi_p(t, k=0):
        t = np.asarray(t, dtype=np.float64)
        return [w0 * t + 0.5 * al * t * t, w0 + al * t, np.full_like(t, al)][k]

    def te(t, k=0):
        """TE = Σ A_h sin(h z_p φ_p + φ_h) and its first two time derivatives."""
        t = np.asarray(t, dtype=np.float64)
        ph, w, a = phi_p(t), phi_p(t, 1), phi_p(t, 2)
        out = np.zeros_like(t)
        for h, (amp, p0) in enumerate(zip(amplitudes_m, m.phases), start=1):
            arg = h * zp * ph + p0
            if k == 0:
                out += amp * np.sin(arg)
            elif k == 1:
                out += amp * h * zp * w * np.cos(arg)
            else:
                out += amp * (h * zp * a * np.cos(arg) - (h * zp * w) ** 2 * np.sin(arg))
        return out

    def phi_g(t, k=0):
        return (rbp * phi_p(t, k) - te(t, k)) / rbg

    rng = np.random.default_rng(seed)
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    with RecordingWriter(path, rig_toml(rpm_from, torque_Nm), metadata={"generator": "scripts/make_campaign.py",
                                                                       "ramp_rpm": [rpm_from, rpm_to]}) as w:
        for shaft, f in (("pinion", phi_p), ("gear", phi_g)):
            tick, _ = simulate_edges(lambda t, f=f: f(t, 0), lambda t, f=f: f(t, 1), duration_s, LINES, COUNTER_HZ)
            start = int(rng.integers(0, 1 << 30))
            w.edge_stream(f"/rig/encoder/{shaft}", T0_NS + int(round(tick[0] * 1e9 / COUNTER_HZ)), COUNTER_HZ,
                          tick + start, counter_range=1 << 32)
        ts = np.arange(int(duration_s * ACC_RATE)) / ACC_RATE
        acc = te(ts, 2) + 0.05 * rng.standard_normal(ts.size)
        w.sampled_stream("/rig/acc/loa", T0_NS, ACC_RATE, (acc / G0 * 0.1).astype(np.float32), "V")
        tt = np.arange(int(duration_s * TORQUE_RATE)) / TORQUE_RATE
        w.sampled_stream("/rig/torque/pinion", T0_NS, TORQUE_RATE,
                         (torque_Nm + 2.0 * rng.standard_normal(tt.size)).astype(np.float32), "Nm")
    return path


def repeat_amplitudes(variant: str, repeat: int) -> tuple[float, ...]:
    """TE amplitudes of repeat ``repeat`` (0-based) of a variant: the first order moved by
    ``REPEAT_STEP`` per repeat."""
    a = list(VARIANTS[variant])
    a[0] *= 1.0 + REPEAT_STEP * repeat
    return tuple(a)


def _toml_entry(rel: str, variant: str, rpm: float, torque: float, repeat: int) -> str:
    return (f'[[recording]]\npath = "{rel}"\nvariant = "{variant}"\nspeed_rpm = {rpm:g}\n'
            f"torque_Nm = {torque:g}\nrepeat = {repeat}\n")


def make_known(out: str | Path, *, repeats: int = 1, speeds=SPEEDS_RPM, duration_s: float = 0.08,
               variants=tuple(VARIANTS), runup: bool = False) -> Path:
    """The ``known`` campaign in ``out`` (recordings in ``out/<variant>/``); returns its campaign.toml.
    ``runup``: add a kinematic run-up of the baseline from the lowest to the highest speed
    (:func:`write_ramp`, 0.3 s; the virtual rig cannot make run-ups yet)."""
    out = Path(out)
    lines = ['[campaign]\nname = "known-motion campaign: tip relief against baseline"\nbaseline = "baseline"\n']
    seed = 0
    for v in variants:
        for rpm in speeds:
            for r in range(repeats):
                rel = f"{v}/run_{int(rpm)}rpm_{r}.mcap"
                write_known(out / rel, rpm, repeat_amplitudes(v, r), duration_s=duration_s, seed=seed)
                seed += 1
                lines.append(_toml_entry(rel, v, rpm, TORQUE_NM, r))
    if runup:
        write_ramp(out / "baseline" / "runup.mcap", min(speeds), max(speeds), duration_s=0.3, seed=seed)
        lines.append(f'[[recording]]\npath = "baseline/runup.mcap"\nvariant = "baseline"\n'
                     f"torque_Nm = {TORQUE_NM:g}\nrunup = true\n")
    toml = out / "campaign.toml"
    toml.write_text("\n".join(lines))
    return toml


def make_physics(out: str | Path, *, speeds=SPEEDS_RPM, duration_s: float = 0.3) -> Path:
    """The ``physics`` campaign (virtual rig, seed003_rig with and without the flank modification)."""
    import importlib.util
    import inspect

    from rigpipe.dynamics.cards import load_card
    from rigpipe.synth import SynthOptions, synth

    spec = importlib.util.spec_from_file_location("make_recordings", ROOT / "scripts" / "make_recordings.py")
    mr = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mr)
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    card = load_card("seed003_rig")
    lines = ['[campaign]\nname = "virtual rig: seed 003 flank modification"\nbaseline = "unmodified"\n']
    torque = 2139.7
    for i, variant in enumerate(("unmodified", "modified")):
        rig = out / f"{variant}.rig.toml"
        rig.write_text(mr.rig_text(card, variant == "modified"))
        for j, rpm in enumerate(speeds):
            rel = f"{variant}/run_{int(rpm)}rpm.mcap"
            (out / variant).mkdir(exist_ok=True)
            synth(card, rig, duration_s, out / rel, pinion_speed_rpm=rpm, pinion_torque_Nm=torque,
                  options=SynthOptions(seed=10 * i + j))
            lines.append(_toml_entry(rel, variant, rpm, torque, 0))
    if "speed_profile" in inspect.signature(synth).parameters:   # the virtual rig's speed profiles (issue 14 §2)
        from rigpipe.dynamics.runup_sim import SpeedProfile

        rel = "unmodified/runup.mcap"
        synth(card, out / "unmodified.rig.toml", 1.0, out / rel, pinion_torque_Nm=torque,
              speed_profile=SpeedProfile.ramp(min(speeds), max(speeds), 1.0), options=SynthOptions(seed=99))
        lines.append(f'[[recording]]\npath = "{rel}"\nvariant = "unmodified"\ntorque_Nm = {torque:g}\nrunup = true\n')
    toml = out / "campaign.toml"
    toml.write_text("\n".join(lines))
    return toml


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, default=ROOT / "campaign_demo")
    ap.add_argument("--kind", choices=("known", "physics"), default="known")
    ap.add_argument("--repeats", type=int, default=2, help="runs per variant and speed (known kind)")
    ap.add_argument("--duration", type=float, default=None, help="s per recording (known 0.08, physics 0.3)")
    ap.add_argument("--no-runup", action="store_true", help="known kind: leave out the kinematic run-up")
    a = ap.parse_args(argv)
    if a.kind == "known":
        toml = make_known(a.out, repeats=a.repeats, duration_s=a.duration or 0.08, runup=not a.no_runup)
    else:
        toml = make_physics(a.out, duration_s=a.duration or 0.3)
    print(f"wrote {toml} ({sum(1 for _ in toml.parent.rglob('*.mcap'))} recordings)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
