"""Regenerate docs/img/compare_report.png: the demo comparison's report in headless Chromium.

Run after ``make demo`` (it reads demo_out/seed003_*.rigpipe):
``.venv/bin/python docs/img/make_70_compare.py``
"""
from __future__ import annotations

import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT))

from rigpipe.compare_api import compare  # noqa: E402


def main() -> int:
    browser = shutil.which("chromium") or shutil.which("chromium-browser") or shutil.which("google-chrome")
    if browser is None:
        print("no chromium (apt-get install chromium)", file=sys.stderr)
        return 1
    demo = ROOT / "demo_out"
    with tempfile.TemporaryDirectory() as d:
        d = Path(d)
        compare(demo / "seed003_modified.rigpipe", "seed003_rig", baseline=demo / "seed003_unmodified.rigpipe",
                out=d / "cmp")
        shot = d / "shot.png"
        subprocess.run([browser, "--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
                        "--disable-background-networking", "--disable-component-update", "--disable-sync",
                        "--hide-scrollbars", f"--user-data-dir={d / 'profile'}", f"--screenshot={shot}",
                        "--window-size=1280,1700", (d / "cmp" / "report.html").as_uri()],
                       check=True, capture_output=True, timeout=120)
        from PIL import Image

        a = Image.open(shot).convert("RGB").crop((0, 0, 1280, 1460))
        a = a.resize((900, int(1460 * 900 / 1280)), Image.LANCZOS)
        out = ROOT / "docs" / "img" / "compare_report.png"
        a.quantize(colors=128, method=Image.Quantize.FASTOCTREE).save(out, optimize=True)
        print(f"wrote {out} ({out.stat().st_size // 1024} KB)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
