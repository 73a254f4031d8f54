"""docs/architecture.md stays true: every module is listed (and every listed one exists), the
pure physics (rigpipe.gears, rigpipe.dynamics) imports nothing from the pipeline layers, and the
domain packages (io, store, signal, derive, compare) import nothing from the orchestration layer
above them (ingest_api, compare_api, campaign, export, record) nor from viz, report or cli."""
from __future__ import annotations

import ast
import re
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
FORBIDDEN = ("rigpipe.io", "rigpipe.store", "rigpipe.viz", "rigpipe.report", "rigpipe.cli",
             "rigpipe.compare", "rigpipe.derive")
#: the domain layers (a package folder and/or a module file each; rigpipe.store_writer is the
#: store's writer, rigpipe.runup the run-up analysis derive attaches)
DOMAIN = ("io", "store", "store_writer", "signal", "derive", "runup", "compare")
#: what the domain must not import: the orchestration layer above it, and the outputs beside it
#: (``rigpipe.ingest`` is the package root's shortcut to rigpipe.ingest_api.ingest)
ABOVE_DOMAIN = ("rigpipe.ingest_api", "rigpipe.ingest", "rigpipe.compare_api", "rigpipe.campaign",
                "rigpipe.export", "rigpipe.record", "rigpipe.viz", "rigpipe.report", "rigpipe.cli")
#: known violations still to be fixed: "path imports module" -> reason (an entry no longer needed fails)
DOMAIN_ALLOWED: dict[str, str] = {}


def _listed() -> list[str]:
    text = (ROOT / "docs" / "architecture.md").read_text(encoding="utf-8")
    section = text.split("\n## Modules\n", 1)[1]
    return re.findall(r"^- `([\w/.]+\.py)` — \S", section, re.M)


def test_module_list_complete_and_true():
    listed = _listed()
    assert len(listed) == len(set(listed)), "a module is listed twice"
    modules = {p.relative_to(ROOT).as_posix() for p in (ROOT / "rigpipe").rglob("*.py")}
    assert sorted(modules - set(listed)) == [], "modules missing from docs/architecture.md"
    assert sorted(p for p in listed if not (ROOT / p).is_file()) == [], "listed modules that do not exist"


def _imports(path: Path, pkg: tuple[str, ...] | None = None) -> set[str]:
    """Absolute names of every module imported anywhere in ``path`` (relative imports resolved
    against its package ``pkg``, by default from its place under the repository)."""
    if pkg is None:
        pkg = path.relative_to(ROOT).parts[:-1]
    out: set[str] = set()
    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"), str(path))):
        if isinstance(node, ast.Import):
            out.update(a.name for a in node.names)
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = ".".join(pkg[:len(pkg) - node.level + 1])
                mod = f"{base}.{node.module}" if node.module else base
            else:
                mod = node.module or ""
            out.add(mod)
            out.update(f"{mod}.{a.name}" for a in node.names)   # from rigpipe import store
    return out


def test_import_parser_sees_function_level_and_relative_imports(tmp_path):
    # the check below must be able to fail: a lazy import inside a function counts
    p = tmp_path / "probe.py"
    p.write_text("def f():\n    from rigpipe.store import Store\n    from ..viz import rerun_log\n")
    found = _imports(p, ("rigpipe", "gears"))
    assert {"rigpipe.store", "rigpipe.viz", "rigpipe.viz.rerun_log"} <= found


def test_physics_imports_no_pipeline_layer():
    bad = []
    for pkg in ("gears", "dynamics"):
        for path in sorted((ROOT / "rigpipe" / pkg).rglob("*.py")):
            for mod in sorted(_imports(path)):
                if any(mod == f or mod.startswith(f + ".") for f in FORBIDDEN):
                    bad.append(f"{path.relative_to(ROOT)} imports {mod}")
    assert bad == []


def _layer_files(name: str, root: Path = ROOT) -> list[Path]:
    """The source files of layer ``name``: ``rigpipe/<name>.py`` and/or everything under ``rigpipe/<name>/``."""
    base = root / "rigpipe"
    files = [base / f"{name}.py"] if (base / f"{name}.py").is_file() else []
    return files + (sorted((base / name).rglob("*.py")) if (base / name).is_dir() else [])


def _violations(layers, forbidden, root: Path = ROOT) -> list[str]:
    bad = []
    for name in layers:
        for path in _layer_files(name, root):
            for mod in sorted(_imports(path, path.relative_to(root).parts[:-1])):
                if any(mod == f or mod.startswith(f + ".") for f in forbidden):
                    bad.append(f"{path.relative_to(root).as_posix()} imports {mod}")
    return bad


def test_domain_check_sees_a_lazy_import_of_orchestration(tmp_path):
    # the check below must be able to fail: function-level, relative and package-root imports count
    (tmp_path / "rigpipe" / "compare").mkdir(parents=True)
    (tmp_path / "rigpipe" / "compare" / "probe.py").write_text(
        "import numpy\nfrom rigpipe.compare.table import Comparison\n"
        "def f():\n    from rigpipe.compare_api import compare\n    from ..viz import compare_rerun\n"
        "    from rigpipe import ingest\n")
    (tmp_path / "rigpipe" / "derive.py").write_text("def g():\n    import rigpipe.report.html\n")
    bad = _violations(("compare", "derive", "io"), ABOVE_DOMAIN, tmp_path)
    assert bad == ["rigpipe/compare/probe.py imports rigpipe.compare_api",
                   "rigpipe/compare/probe.py imports rigpipe.compare_api.compare",
                   "rigpipe/compare/probe.py imports rigpipe.ingest",
                   "rigpipe/compare/probe.py imports rigpipe.viz",
                   "rigpipe/compare/probe.py imports rigpipe.viz.compare_rerun",
                   "rigpipe/derive.py imports rigpipe.report.html"], bad


def test_domain_imports_no_orchestration_viz_report_or_cli():
    """io -> store -> signal -> derive -> compare reach neither up into the orchestration layer
    (rigpipe.ingest_api, rigpipe.compare_api, rigpipe.campaign, rigpipe.export, rigpipe.record)
    nor sideways into rigpipe.viz / rigpipe.report / rigpipe.cli (issue 14)."""
    assert all(_layer_files(name) for name in DOMAIN), "a domain layer has no source file"
    bad = _violations(DOMAIN, ABOVE_DOMAIN)
    assert sorted(set(bad) - set(DOMAIN_ALLOWED)) == [], "domain imports above itself"
    assert sorted(set(DOMAIN_ALLOWED) - set(bad)) == [], "allow-list entries no longer needed"
