"""MkDocs hook (``hooks:`` in mkdocs.yml): reference pages generated from the code at build time.

A page that contains one of these markers (an HTML comment alone on a line) gets it replaced:

- ``<!-- rigpipe:cli -->``: every command of the typer app (``rigpipe.cli.main.app``), walked
  as click commands: usage, the command's own help text, and a table of its arguments and
  options with their help records (what ``--help`` shows).
- ``<!-- rigpipe:rig-schema -->``: ``schemas/rig.schema.json`` as tables, one per table of
  the rig description, with type, whether required, constraints and description.
- ``<!-- rigpipe:model-cards -->``: the bundled model cards (``sims/*.toml``, loaded with
  :func:`rigpipe.dynamics.cards.load_card`): type, gear pair, operating point, every
  parameter with its value and source, tolerances and validity ranges.

So these pages cannot drift from the code: they *are* the code's own descriptions. A marker
that a page names but this hook does not know fails the build (an unknown marker is an error,
not silently left in the page).
"""
from __future__ import annotations

import json
import re
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
MARKER = re.compile(r"^<!-- rigpipe:([a-z-]+) -->$", re.M)


def _esc(text: str) -> str:
    """Text for a Markdown table cell: one line, pipes escaped."""
    return " ".join(str(text).split()).replace("|", "\\|")


# --------------------------------------------------------------------------- CLI

def _is_group(cmd) -> bool:
    # typer vendors its own click (typer._click): duck-type rather than isinstance(click.Group)
    return hasattr(cmd, "list_commands") and hasattr(cmd, "get_command")


def _walk_commands(cmd, ctx, path: list[str]):
    import typer

    yield path, cmd, ctx
    if _is_group(cmd):
        for name in cmd.list_commands(ctx):
            sub = cmd.get_command(ctx, name)
            if sub is None or getattr(sub, "hidden", False):
                continue
            sub_ctx = typer.Context(sub, info_name=name, parent=ctx)
            yield from _walk_commands(sub, sub_ctx, [*path, name])


def render_cli() -> str:
    """Markdown for every command of the rigpipe typer app."""
    import typer

    if str(ROOT) not in sys.path:
        sys.path.insert(0, str(ROOT))
    from rigpipe.cli.main import app

    root = typer.main.get_command(app)
    ctx = typer.Context(root, info_name="rigpipe")
    out = []
    for path, cmd, cctx in _walk_commands(root, ctx, ["rigpipe"]):
        name = " ".join(path)
        level = "#" * min(2 + len(path) - 1, 4)
        out.append(f"{level} `{name}`\n")
        out.append("```text\n" + f"{name} {' '.join(cmd.collect_usage_pieces(cctx))}".rstrip() + "\n```\n")
        help_text = (cmd.help or "").replace("\\[", "[").strip("\n")
        if help_text:
            out.append("```text\n" + help_text + "\n```\n")
        rows = []
        for param in cmd.get_params(cctx):
            rec = param.get_help_record(cctx)
            if rec is None:
                continue
            kind = "argument" if param.param_type_name == "argument" else "option"
            rows.append(f"| `{_esc(rec[0])}` | {kind} | {_esc(rec[1])} |")
        if rows:
            out.append("| name | | help |\n| --- | --- | --- |\n" + "\n".join(rows) + "\n")
        if _is_group(cmd):
            subs = [n for n in cmd.list_commands(cctx) if not getattr(cmd.get_command(cctx, n), "hidden", False)]
            out.append("Subcommands: " + ", ".join(f"`{name} {s}`" for s in subs) + ".\n")
    return "\n".join(out)


# --------------------------------------------------------------------------- rig schema

def _resolve(node: dict, schema: dict) -> dict:
    while isinstance(node, dict) and "$ref" in node:
        ref = node["$ref"]
        if not ref.startswith("#/"):
            raise ValueError(f"schemas/rig.schema.json: $ref {ref}: only local references are rendered")
        target = schema
        for part in ref[2:].split("/"):
            target = target[part]
        node = {**target, **{k: v for k, v in node.items() if k != "$ref"}}
    return node


def _type_of(node: dict, schema: dict) -> str:
    node = _resolve(node, schema)
    if "enum" in node:
        return " \\| ".join(f"`{v}`" for v in node["enum"])
    if "const" in node:
        return f"`{node['const']}`"
    for key in ("oneOf", "anyOf"):
        if key in node and "type" not in node:
            return " or ".join(_type_of(alt, schema) for alt in node[key])
    t = node.get("type", "any")
    if isinstance(t, list):
        t = " or ".join(t)
    if t == "array" and "items" in node:
        items = _resolve(node["items"], schema)
        n = ""
        if node.get("minItems") == node.get("maxItems") and node.get("minItems") is not None:
            n = f"{node['minItems']} × "
        inner = "table" if items.get("type") == "object" else _type_of(items, schema)
        return f"array of {n}{inner}"
    return "table" if t == "object" else t


def _constraints(node: dict, schema: dict) -> str:
    node = _resolve(node, schema)
    if node.get("type") == "array" and "items" in node:
        node = {**_resolve(node["items"], schema), **{k: v for k, v in node.items() if k not in ("items", "type")}}
    parts = []
    for key, sym in (("minimum", "≥"), ("exclusiveMinimum", ">"), ("maximum", "≤"), ("exclusiveMaximum", "<")):
        if key in node and not isinstance(node[key], bool):
            parts.append(f"{sym} {node[key]:g}")
    if "minLength" in node:
        parts.append(f"length ≥ {node['minLength']}")
    if "maxLength" in node:
        parts.append(f"length ≤ {node['maxLength']}")
    if "pattern" in node:
        parts.append(f"pattern `{node['pattern']}`")
    return ", ".join(parts)


def _schema_tables(node: dict, schema: dict, title: str, out: list[str]) -> None:
    node = _resolve(node, schema)
    props = node.get("properties", {})
    if not props:
        return
    required = set(node.get("required", []))
    out.append(f"### `{title}`\n")
    if node.get("description"):
        out.append(_esc(node["description"]) + "\n")
    rows = ["| key | type | required | constraints | description |", "| --- | --- | --- | --- | --- |"]
    nested = []
    for key, sub in props.items():
        r = _resolve(sub, schema)
        rows.append(f"| `{key}` | {_type_of(sub, schema)} | {'yes' if key in required else ''} | "
                    f"{_esc(_constraints(sub, schema))} | {_esc(r.get('description', ''))} |")
        if r.get("type") == "object" and r.get("properties"):
            nested.append((f"{title}.{key}" if title != "top level" else key, r))
        elif r.get("type") == "array" and _resolve(r.get("items", {}), schema).get("properties"):
            nested.append((f"{title}.{key}[]" if title != "top level" else f"{key}[]", _resolve(r["items"], schema)))
    out.append("\n".join(rows) + "\n")
    for cond in node.get("allOf", []):  # per-kind requirements (if kind == ... then required ...)
        kind = cond.get("if", {}).get("properties", {}).get("kind", {}).get("const")
        then = cond.get("then", {})
        if kind is None:
            continue
        req = list(then.get("required", []))
        for k, v in then.get("properties", {}).items():
            req += [f"{k}.{x}" for x in v.get("required", [])]
        out.append(f"- `kind = \"{kind}\"` requires " + ", ".join(f"`{x}`" for x in req) + ".")
    for key in ("oneOf", "anyOf"):
        alts = [a.get("required") for a in node.get(key, []) if a.get("required")]
        if alts:
            word = "exactly one of" if key == "oneOf" else "at least one of"
            out.append(f"- {word} " + ", ".join("`" + " + ".join(a) + "`" for a in alts) + ".")
    if node.get("allOf") or node.get("oneOf") or node.get("anyOf"):
        out.append("")
    for t, sub in nested:
        _schema_tables(sub, schema, t, out)


def render_rig_schema() -> str:
    schema = json.loads((ROOT / "schemas" / "rig.schema.json").read_text(encoding="utf-8"))
    out: list[str] = []
    required = ", ".join(f"`[{k}]`" for k in schema.get("required", []))
    out.append(f"Required tables: {required}. Unknown keys are an error "
               "(`additionalProperties: false`) wherever the schema says so.\n")
    _schema_tables(schema, schema, "top level", out)
    return "\n".join(out)


# --------------------------------------------------------------------------- model cards

def _fmt_value(v) -> str:
    if isinstance(v, float):
        return f"{v:.6g}"
    if isinstance(v, list):
        return "[" + ", ".join(_fmt_value(x) for x in v) + "]"
    return str(v)


def _flat(tab: dict, prefix: str = ""):
    for k, v in tab.items():
        if isinstance(v, dict) and "value" in v:
            yield prefix + k, v["value"], v.get("source", "")
        elif isinstance(v, dict):
            yield from _flat(v, f"{prefix}{k}.")
        else:
            yield prefix + k, v, ""


def render_model_cards() -> str:
    if str(ROOT) not in sys.path:
        sys.path.insert(0, str(ROOT))
    from rigpipe.dynamics.cards import list_cards, load_card

    out = []
    names = list_cards()
    out.append("| card | type | gear pair | speed (rpm) | torque (N·m) | chosen by us | description |")
    out.append("| --- | --- | --- | --- | --- | --- | --- |")
    cards = [load_card(n) for n in names]
    for c in cards:
        s = c.summary()
        gp = s["gear_pair"]
        g = "–" if gp is None else f"{gp['teeth'][0]}/{gp['teeth'][1]}, mn {gp['normal_module_mm']:g} mm, β {gp['helix_angle_deg']:g}°"
        op = s["operating_point"]
        out.append(f"| [`{c.name}`](#{c.name}) | `{c.model_type}` | {g} | "
                   f"{op.get('pinion_speed_rpm', float('nan')):g} | {op.get('pinion_torque_Nm', float('nan')):g} | "
                   f"{len(s['chosen_by_us'])} | {_esc(c.description)} |")
    out.append("")
    for c in cards:
        raw = c.raw
        out.append(f"## {c.name}\n")
        out.append(f"`sims/{Path(c.path).name}`, model type `{c.model_type}`. {_esc(c.description)}\n")
        srcs = raw.get("model", {}).get("sources", [])
        if srcs:
            out.append("Sources: " + "; ".join(_esc(s) for s in srcs) + " ([references](../references.md)).\n")
        for table in ("operating_point", "params"):
            rows = list(_flat(raw.get(table, {})))
            if not rows:
                continue
            out.append(f"| `{table}` | value | source |\n| --- | --- | --- |")
            out.append("\n".join(f"| `{k}` | {_esc(_fmt_value(v))} | {_esc(src)} |" for k, v, src in rows) + "\n")
        for table, head in (("tolerances", "relative tolerance"), ("validity", "range")):
            rows = list(_flat(raw.get(table, {})))
            if rows:
                out.append(f"| `{table}` | {head} |\n| --- | --- |")
                out.append("\n".join(f"| `{k}` | {_esc(_fmt_value(v))} |" for k, v, _ in rows) + "\n")
    return "\n".join(out)


RENDERERS = {"cli": render_cli, "rig-schema": render_rig_schema, "model-cards": render_model_cards}


def on_page_markdown(markdown: str, page, config, files) -> str:  # MkDocs hook event
    def sub(m: re.Match) -> str:
        name = m.group(1)
        if name not in RENDERERS:
            raise ValueError(f"{page.file.src_uri}: unknown marker <!-- rigpipe:{name} --> "
                             f"(known: {', '.join(sorted(RENDERERS))})")
        return RENDERERS[name]()

    return MARKER.sub(sub, markdown)
