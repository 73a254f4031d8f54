"""Every code block of the tutorials (docs/tutorials/*.md) runs, in order, as a newcomer would
type it, so the tutorials cannot drift from the code (issue 16 §2).

Rules of a tutorial page (also in docs/getting-started.md, "How the tutorials are tested"):

- ```bash blocks are shell commands, ```python blocks are Python; both run, in page order, in ONE
  bash session (``set -euo pipefail``; a Python block runs as ``python - <<EOF``), so a ``cd`` or a
  variable carries over like in a terminal. A non-zero exit of any command fails the test, naming
  the page, the block's line and its output.
- ``<!-- write: PATH -->`` on the line before a fence (any language: toml, dbc, ...): the block is a
  file the reader writes; the runner writes it to PATH before the next block.
- Blocks in any other language (console, text) are shown, not run: output, or a command that opens
  a window (the Rerun viewer).
- The page runs in an empty folder holding only links to the repository's ``recordings/``,
  ``sims/``, ``schemas/`` and ``scripts/`` (what a reader in the clone's root sees); the test checks afterwards
  that nothing was written into them. rigpipe is the one under test (PYTHONPATH = this checkout),
  COLUMNS=80 and stdout is a pipe, as in CI.

Run one page by hand: ``python tests/test_docs_tutorials.py docs/tutorials/own-rig.md``.
"""
from __future__ import annotations

import os
import re
import subprocess
import sys
import tempfile
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
TUTORIALS = sorted((ROOT / "docs" / "tutorials").glob("*.md"))
RUN_LANGS = {"bash", "python"}
SHARED = ("recordings", "sims", "schemas", "scripts")
FENCE = re.compile(r"^(`{3,})([\w+-]*)[^\n]*$")
WRITE = re.compile(r"^<!--\s*write:\s*(\S+)\s*-->\s*$")


def extract_blocks(text: str) -> list[dict]:
    """Fenced blocks of a Markdown page: language, body, 1-based line of the fence, and the
    ``write`` target named by a ``<!-- write: PATH -->`` comment on the line before."""
    lines = text.splitlines()
    blocks, i = [], 0
    while i < len(lines):
        m = FENCE.match(lines[i])
        if not m:
            i += 1
            continue
        ticks, lang, start = m.group(1), m.group(2).lower(), i
        j = i + 1
        while j < len(lines) and not lines[j].startswith(ticks):
            j += 1
        if j == len(lines):
            raise ValueError(f"line {start + 1}: code block never closed")
        prev = lines[start - 1] if start > 0 else ""
        w = WRITE.match(prev.strip())
        blocks.append({"lang": lang, "body": "\n".join(lines[start + 1:j]) + "\n", "line": start + 1,
                       "write": w.group(1) if w else None})
        i = j + 1
    return blocks


def build_script(blocks: list[dict], python: str) -> tuple[str, int]:
    """One bash script running the blocks in order; returns (script, number of blocks run or written)."""
    parts, n = ["set -euo pipefail"], 0
    for k, b in enumerate(blocks):
        tag = f"RIGPIPE_TUTORIAL_BLOCK_{k}"
        if tag in b["body"]:
            raise ValueError(f"line {b['line']}: block contains the runner's delimiter")
        if b["write"]:
            parts.append(f"echo '>>> block at line {b['line']}: write {b['write']}' >&2")
            parts.append(f"mkdir -p \"$(dirname '{b['write']}')\"")
            parts.append(f"cat > '{b['write']}' <<'{tag}'\n{b['body']}{tag}")
        elif b["lang"] == "bash":
            parts.append(f"echo '>>> block at line {b['line']}: bash' >&2")
            parts.append(b["body"])
        elif b["lang"] == "python":
            parts.append(f"echo '>>> block at line {b['line']}: python' >&2")
            parts.append(f"'{python}' - <<'{tag}'\n{b['body']}{tag}")
        else:
            continue
        n += 1
    return "\n".join(parts) + "\n", n


def run_page(page: Path, workdir: Path, timeout: float = 300.0) -> subprocess.CompletedProcess:
    blocks = extract_blocks(page.read_text(encoding="utf-8"))
    script, n = build_script(blocks, sys.executable)
    if n == 0:
        raise AssertionError(f"{page.relative_to(ROOT)}: no bash/python block to run")
    for name in SHARED:
        (workdir / name).symlink_to(ROOT / name, target_is_directory=True)
    env = {k: v for k, v in os.environ.items() if not k.startswith(("PYTEST", "RIGPIPE_"))}
    env.update(PYTHONPATH=str(ROOT), COLUMNS="80", MPLBACKEND="Agg",
               PATH=os.pathsep.join([str(Path(sys.executable).parent), env.get("PATH", "")]))
    env.pop("DISPLAY", None)
    env.pop("WAYLAND_DISPLAY", None)
    return subprocess.run(["bash", "-c", script], cwd=workdir, env=env, capture_output=True, text=True,
                          timeout=timeout, stdin=subprocess.DEVNULL)


def _listing(d: Path) -> list[tuple[str, int]]:
    return sorted((str(p.relative_to(d)), p.stat().st_size) for p in d.rglob("*"))


@pytest.mark.parametrize("page", TUTORIALS, ids=[p.stem for p in TUTORIALS])
def test_tutorial_runs(page, tmp_path):
    before = {name: _listing(ROOT / name) for name in SHARED}
    proc = run_page(page, tmp_path)
    assert proc.returncode == 0, (
        f"{page.relative_to(ROOT)}: exit {proc.returncode}\n--- stderr (tail)\n{proc.stderr[-4000:]}"
        f"\n--- stdout (tail)\n{proc.stdout[-2000:]}")
    for name in SHARED:
        assert _listing(ROOT / name) == before[name], f"{page.name} wrote into the repository's {name}/"


def test_there_are_tutorials():
    names = {p.stem for p in TUTORIALS}
    assert {"own-rig", "first-recording", "model-card", "can-rig", "runup-campaign"} <= names


def test_extract_blocks_and_script():
    """The extraction the tutorial test relies on: languages, write targets, order, and that a
    failing command fails the script (an independent check of the runner itself)."""
    page = ("text\n<!-- write: a/x.toml -->\n```toml\nk = 1\n```\n```bash\ncat a/x.toml\n```\n"
            "```console\n$ not run\n```\n```python\nprint(open('a/x.toml').read().strip())\n```\n")
    blocks = extract_blocks(page)
    assert [(b["lang"], b["write"], b["line"]) for b in blocks] == [
        ("toml", "a/x.toml", 3), ("bash", None, 6), ("console", None, 9), ("python", None, 12)]
    script, n = build_script(blocks, sys.executable)
    assert n == 3 and "not run" not in script
    with tempfile.TemporaryDirectory() as d:
        ok = subprocess.run(["bash", "-c", script], cwd=d, capture_output=True, text=True)
        assert ok.returncode == 0 and ok.stdout.split() == ["k", "=", "1", "k", "=", "1"]
        bad, _ = build_script(extract_blocks("```bash\nfalse\necho after\n```\n"), sys.executable)
        failed = subprocess.run(["bash", "-c", bad], cwd=d, capture_output=True, text=True)
        assert failed.returncode != 0 and "after" not in failed.stdout
    with pytest.raises(ValueError, match="never closed"):
        extract_blocks("```bash\necho\n")


if __name__ == "__main__":  # python tests/test_docs_tutorials.py docs/tutorials/PAGE.md [...]
    rc = 0
    for arg in sys.argv[1:]:
        with tempfile.TemporaryDirectory() as d:
            p = run_page(Path(arg).resolve(), Path(d))
            sys.stdout.write(p.stdout)
            sys.stderr.write(p.stderr)
            print(f"{arg}: exit {p.returncode}", file=sys.stderr)
            rc = rc or p.returncode
    sys.exit(rc)
