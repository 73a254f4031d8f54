"""compare benchmark: ``rigpipe compare`` on a 10 s recording vs its simulation alone.

Target (issue 7): compare (operating point, simulation, sensor models, the stored
processing chain, tables, comparison.json, report.html, compare.rrd) takes at
most 3x the time of the card's simulation of the same duration alone.

The 10 s recording is made at run time in a temp dir by the virtual rig
(rigpipe.synth) from sims/seed003_rig.toml, with 2000-line encoders so that making
and ingesting it stays quick (compare reads the derived store; its cost does not
depend on the line count). Nothing is committed.

Both sides are timed the same way: best of two runs after a warm-up (the machine is
shared; the load average is printed). Prints a small table with the ratio and whether
the target is met (exit 0 either way: a benchmark reports, the tests judge).
"""
from __future__ import annotations

import os
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from rigpipe.compare_api import compare  # noqa: E402
from rigpipe.dynamics.cards import load_card  # noqa: E402
from rigpipe.ingest_api import ingest  # noqa: E402
from rigpipe.rig import parse_rig  # noqa: E402
from rigpipe.synth import default_rig_toml, synth  # noqa: E402

DURATION_S = 10.0
TARGET = 3.0


def main() -> int:
    card = load_card("seed003_rig")
    with tempfile.TemporaryDirectory(prefix="bench_compare_") as d:
        d = Path(d)
        text = default_rig_toml(card, lines=2000)
        rig = parse_rig(text, "bench.rig.toml")
        t0 = time.perf_counter()
        res = synth(card, rig, duration_s=DURATION_S, out_path=d / "rec.mcap")
        t1 = time.perf_counter()
        st = ingest(res.path, quiet=True)
        t2 = time.perf_counter()
        compare(st.path, card, out=d / "warm")            # warm-up: imports, numba, matplotlib fonts
        t_compare = float("inf")
        for k in range(2):                                  # best of 2, like the simulation below
            t3 = time.perf_counter()
            ck = compare(st.path, card, out=d / f"out{k}")
            dt = time.perf_counter() - t3
            if dt < t_compare:
                t_compare, c = dt, ck
        dur = float(c.simulation["duration_s"])
        ts = []
        for _ in range(2):
            t4 = time.perf_counter()
            card.simulate(rig.gear_pair, pinion_speed_rpm=c.operating_point["pinion_speed_rpm"],
                          pinion_torque_Nm=c.operating_point["pinion_torque_Nm"], duration_s=dur)
            ts.append(time.perf_counter() - t4)
        t_sim = min(ts)
    ratio = t_compare / t_sim
    print(f"recording: {DURATION_S:.0f} s (synth {t1 - t0:.1f} s, ingest {t2 - t1:.1f} s); "
          f"load average {' '.join(f'{x:.2f}' for x in os.getloadavg())} on {os.cpu_count()} cores")
    print(f"{'step':<32}{'time [s]':>10}")
    for k, v in c.timings.items():
        print(f"  {k:<30}{v:>10.3f}")
    print(f"{'simulation alone (' + format(dur, '.2f') + ' s)':<32}{t_sim:>10.3f}")
    print(f"{'compare':<32}{t_compare:>10.3f}")
    print(f"ratio compare / simulation: {ratio:.2f}  (target <= {TARGET:g})  {'ok' if ratio <= TARGET else 'MISSED'}")
    if ratio > TARGET:
        print("  see the rows: chain_s is the stored chain on the simulated signals (only the outputs compare "
              "tabulates), report_s the HTML report's figures")
    return 0


if __name__ == "__main__":
    sys.exit(main())
