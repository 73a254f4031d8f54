"""Run every benchmark (bench/bench_*.py), each in its own interpreter so that
timings and peak-memory figures are its own. Each prints its ratios.

``python bench/run.py scale can`` runs only the scripts whose names contain one of the words.
``BENCH_SCALE_MINUTES="1 4"`` chooses the durations of bench_scale.py (default 1 4 16: 21 minutes
of recording, each generated, read by the floor and ingested; 1 minute cost ~2-4 min on the
shared 2-core machine with the whole-array ingest, see docs/long-recordings.md; a worker past
16 GB RSS is killed and reported).
"""
from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

here = Path(__file__).resolve().parent
failed = []
only = sys.argv[1:]
for script in sorted(here.glob("bench_*.py")):
    if only and not any(o in script.name for o in only):
        continue
    print(f"\n===== {script.name} =====", flush=True)
    extra = []
    if script.name == "bench_scale.py" and os.environ.get("BENCH_SCALE_MINUTES"):
        extra = ["--minutes", *os.environ["BENCH_SCALE_MINUTES"].split()]
    rc = subprocess.call([sys.executable, str(script), *extra], cwd=here.parent)
    if rc:
        failed.append(script.name)
if failed:
    print("\nbenchmarks that failed:", ", ".join(failed))
    sys.exit(1)
