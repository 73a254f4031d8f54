"""The documentation site (issue 16 §2): `mkdocs build --strict` passes, the generated reference
pages hold what the code defines, the navigation lists exactly the pages in docs/, and the README
is the short page a newcomer reads first.

The truths are taken independently of the hook that renders the pages: the command tree from
typer/click, the card names from sims/*.toml, the rig keys from schemas/rig.schema.json.
"""
from __future__ import annotations

import importlib.util
import json
import os
import re
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
DOCS = ROOT / "docs"


def _nav_pages(nav) -> list[str]:
    out = []
    for item in nav:
        if isinstance(item, str):
            out.append(item)
        elif isinstance(item, dict):
            for v in item.values():
                out.extend(_nav_pages(v) if isinstance(v, list) else [v])
    return out


def _load_config() -> dict:
    yaml = pytest.importorskip("yaml")  # a dependency of mkdocs
    return yaml.safe_load((ROOT / "mkdocs.yml").read_text(encoding="utf-8"))


def test_nav_lists_every_page_and_only_pages_that_exist():
    """mkdocs --strict enforces this too (validation.nav.omitted_files / not_found); this says
    which page, without a build. A helper's new docs/<topic>.md must be added to the nav."""
    nav = _nav_pages(_load_config()["nav"])
    pages = {str(p.relative_to(DOCS)) for p in DOCS.rglob("*.md") if "_hooks" not in p.parts}
    missing = sorted(p for p in nav if not (DOCS / p).is_file())
    omitted = sorted(pages - set(nav))
    assert missing == [], f"mkdocs.yml nav names pages that do not exist: {missing}"
    assert omitted == [], f"pages in docs/ that mkdocs.yml's nav does not list (add them): {omitted}"
    assert len(nav) == len(set(nav)), "a page is listed twice in the nav"


def test_hook_rejects_an_unknown_marker():
    spec = importlib.util.spec_from_file_location("rigpipe_docs_hook", DOCS / "_hooks" / "rigpipe_docs.py")
    hook = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(hook)

    class Page:
        class file:
            src_uri = "x.md"

    assert hook.on_page_markdown("no marker here\n", Page, None, None) == "no marker here\n"
    with pytest.raises(ValueError, match="unknown marker"):
        hook.on_page_markdown("a\n<!-- rigpipe:nonsense -->\n", Page, None, None)


def _command_paths() -> list[str]:
    import typer

    from rigpipe.cli.main import app

    out = []

    def walk(cmd, path):
        out.append(" ".join(path))
        if hasattr(cmd, "list_commands"):  # a group (typer vendors click: no isinstance)
            ctx = typer.Context(cmd)
            for name in cmd.list_commands(ctx):
                walk(cmd.get_command(ctx, name), [*path, name])

    walk(typer.main.get_command(app), ["rigpipe"])
    return out


@pytest.fixture(scope="module")
def site(tmp_path_factory):
    for mod in ("mkdocs", "material", "mkdocstrings", "mkdocstrings_handlers.python"):
        pytest.importorskip(mod, reason="the docs extra (pip install -e '.[docs]'; make test installs it)")
    out = tmp_path_factory.mktemp("site")
    env = {**os.environ, "PYTHONPATH": str(ROOT), "NO_MKDOCS_2_WARNING": "1"}
    proc = subprocess.run([sys.executable, "-m", "mkdocs", "build", "--strict", "--site-dir", str(out)],
                          cwd=ROOT, env=env, capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, f"mkdocs build --strict failed:\n{proc.stderr[-6000:]}"
    return out


def _text(html_file: Path) -> str:
    import html

    return html.unescape(re.sub(r"<[^>]+>", "", html_file.read_text(encoding="utf-8")))


def test_site_builds_strict_with_every_command(site):
    text = _text(site / "reference" / "cli" / "index.html")
    paths = _command_paths()
    assert len(paths) >= 15  # rigpipe, 10 commands, sim's 6 subcommands, can info ...
    for path in paths:
        assert f"{path}" in text, f"command reference lacks {path!r}"
    assert "--harmonics" in text and "--use-card-pair" in text  # options of derive / compare


def test_site_rig_schema_and_model_cards(site):
    schema = json.loads((ROOT / "schemas" / "rig.schema.json").read_text(encoding="utf-8"))
    text = _text(site / "reference" / "rig-schema" / "index.html")
    for key in [*schema["properties"], *schema["properties"]["gear_pair"]["properties"],
                *schema["$defs"]["sensor"]["properties"], *schema["$defs"]["calibration"]["properties"]]:
        assert key in text, f"rig schema page lacks {key!r}"
    cards = _text(site / "reference" / "model-cards" / "index.html")
    for card in sorted(p.stem for p in (ROOT / "sims").glob("*.toml")):
        assert card in cards, card
    assert "chosen by us" in cards and "seed 003" in cards


def test_site_api_from_docstrings(site):
    text = _text(site / "reference" / "api" / "rig" / "index.html")
    assert "load_rig" in text and "Raises" in text and "Parameters" in text  # numpydoc sections rendered
    text = _text(site / "reference" / "api" / "executor" / "index.html")
    assert "LocalExecutor" in text and "DaskExecutor" in text


# --------------------------------------------------------------------------- README

README = ROOT / "README.md"


def test_readme_is_short_and_opens_with_the_two_commands():
    text = README.read_text(encoding="utf-8")
    lines = text.splitlines()
    assert len(lines) <= 200, f"README.md has {len(lines)} lines (at most 200)"
    fence = next(i for i, l in enumerate(lines) if l.startswith("```"))
    first_commands = [l.split("#")[0].strip() for l in lines[fence + 1:fence + 3]]
    assert first_commands == ["make demo", "make test"], first_commands
    assert fence <= 2 and lines[0].startswith("# "), "the README opens with its title and then the two commands"


def test_readme_links_and_pictures_exist():
    text = README.read_text(encoding="utf-8")
    targets = re.findall(r"\]\(([^)#\s]+)", text)
    assert targets, "README links to nothing"
    for t in targets:
        if "://" in t:
            continue
        assert (ROOT / t).exists(), f"README links to {t}, which does not exist"
    pictures = re.findall(r"!\[[^\]]*\]\(([^)]+)\)", text)
    assert pictures and all(p.startswith("docs/img/") for p in pictures)


def test_readme_explains_the_seeds_once():
    text = README.read_text(encoding="utf-8")
    assert "docs/references.md" in text
    assert "../shared" not in text and "shared/" not in text
    low = text.lower()
    assert low.count("source paper") >= 1
