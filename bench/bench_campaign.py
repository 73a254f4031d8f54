"""Benchmark of ``rigpipe campaign`` (issue 14 §3).

Prints
1. the time to process a campaign of 8 small recordings (known motion, scripts/make_campaign.py)
   on 1 and on 2 local worker processes, and the speed-up (target ≥ 1.7×);
2. the time of a second run over the up-to-date campaign against the first run on 2 workers
   (target ≤ 5 %): up-to-date stores are recognised without decoding (input SHA-256, rig,
   version, stages) and an unchanged table and report are not rewritten.

Times: ``processing`` = ingest + derive of every recording (the executor's part), ``total`` =
everything :func:`rigpipe.campaign.run` does (incl. table and report). Inputs are generated at
run time in a temporary folder and deleted. On a shared machine the speed-up is depressed by
the other processes competing for the same cores: the load average is printed beside it.

    python bench/bench_campaign.py [--recordings 8] [--duration 0.2]
"""
from __future__ import annotations

import argparse
import os
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "scripts"))

import make_campaign as mc  # noqa: E402

from rigpipe.campaign import run  # noqa: E402
from rigpipe.campaign.execute import preload  # noqa: E402


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--recordings", type=int, default=8)
    ap.add_argument("--duration", type=float, default=0.2, help="s per recording")
    a = ap.parse_args(argv)
    preload()
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        t0 = time.perf_counter()
        recs = [str(mc.write_known(tmp / "rec" / f"r{i}.mcap", mc.SPEEDS_RPM[i % 3],
                                   mc.VARIANTS[("baseline", "relief")[i % 2]], duration_s=a.duration, seed=i))
                for i in range(a.recordings)]
        mb = sum(Path(r).stat().st_size for r in recs) / 1e6
        print(f"{a.recordings} recordings of {a.duration} s ({mb:.1f} MB) written in {time.perf_counter() - t0:.1f} s")
        res = {}
        for w in (1, 2):
            load = os.getloadavg()[0]
            r = run(recs, workers=w, out=tmp / f"w{w}", report=True)
            assert r.exit_code == 0, [o.error for o in r.outcomes if o.error]
            res[w] = r.timings
            print(f"{w} worker(s): processing {r.timings['processing_s']:.2f} s, total {r.timings['total_s']:.2f} s "
                  f"(load average {load:.1f} on {os.cpu_count()} cores)")
        sp = res[1]["processing_s"] / res[2]["processing_s"]
        print(f"speed-up 2 workers vs 1: {sp:.2f}x processing, {res[1]['total_s'] / res[2]['total_s']:.2f}x total "
              f"(target >= 1.7x) {'ok' if sp >= 1.7 else 'MISSED'}")
        r2 = run(recs, workers=2, out=tmp / "w2", report=True)
        assert all(o.status == "skipped" for o in r2.outcomes) and not r2.rewritten
        frac = r2.timings["total_s"] / res[2]["total_s"]
        print(f"second run (up to date): total {r2.timings['total_s']:.3f} s = {100 * frac:.1f} % of the first "
              f"(target <= 5 %) {'ok' if frac <= 0.05 else 'MISSED'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
