"""What a campaign is made of: recordings with their test conditions, and where their stores go.

Inputs (:func:`collect`) are recording paths, globs (``runs/*.mcap``) and campaign TOML files
(``schemas/campaign.schema.json``)::

    [campaign]
    name = "tip relief study"
    baseline = "unmodified"             # the variant the others are compared with
    conditions = ["oil_temperature_C"]  # tags besides speed and torque that define a condition

    [[recording]]
    path = "runs/unmod_1000_a.mcap"     # relative to this file's folder; a glob is allowed
    variant = "unmodified"
    speed_rpm = 1000
    torque_Nm = 2140
    oil_temperature_C = 60              # any other tag: string, number or boolean

A recording given as a path or glob on the command line has no tags: its variant is ``""``
and its speed and torque are the measured ones.

Stores (:func:`assign_stores`): ``<input name>.rigpipe`` beside the input
(:func:`rigpipe.ingest_api.default_store_path`), or inside ``--out DIR`` under that name; when
two inputs would get the same name there (``a/run.mcap`` and ``b/run.mcap``) each gets the
name plus ``-`` and 8 hex digits of the SHA-256 of its folder's absolute path — a function of
the input alone, so a rerun finds its stores.
"""
from __future__ import annotations

import glob
import hashlib
import json
from dataclasses import dataclass, field
from pathlib import Path

from rigpipe.errors import InputError

SCHEMA_PATH = Path(__file__).resolve().parents[2] / "schemas" / "campaign.schema.json"
#: the keys of a [[recording]] entry that are not tags
RESERVED = ("path", "rig")
GLOB_CHARS = set("*?[")


@dataclass
class Entry:
    """One recording of a campaign.

    input : the recording file; source : where it was listed (``campaign.toml: recording[2]``
    or ``command line``); tags : variant, speed_rpm, torque_Nm and any other tag;
    rig : rig description override; store : the store folder (set by :func:`assign_stores`).
    """

    input: Path
    source: str
    tags: dict = field(default_factory=dict)
    rig: Path | None = None
    store: Path | None = None

    @property
    def variant(self) -> str:
        return str(self.tags.get("variant", ""))


@dataclass
class Campaign:
    """The recordings of a campaign and its settings (``[campaign]`` of the TOML files)."""

    entries: list[Entry]
    name: str = ""
    baseline: str | None = None
    conditions: tuple[str, ...] = ()
    sources: tuple[str, ...] = ()


def campaign_schema() -> dict:
    return json.loads(SCHEMA_PATH.read_text())


def _validate(table: dict, source: str) -> None:
    """The first schema error as one line naming the file, the entry (with its path) and the field."""
    import jsonschema

    from rigpipe.rig import _best_leaf, _format_error

    schema = campaign_schema()
    errors = list(jsonschema.Draft202012Validator(schema).iter_errors(table))
    if not errors:
        return
    errors.sort(key=lambda e: (-len(e.absolute_path), [str(p) for p in e.absolute_path]))
    err = _best_leaf(errors[0])
    path = list(err.absolute_path)
    where = ""
    if len(path) >= 2 and path[0] == "recording" and isinstance(path[1], int):
        rec = table["recording"][path[1]]
        p = rec.get("path") if isinstance(rec, dict) else None
        if isinstance(p, str):
            where = f" ({p})"
    msg = _format_error(err, schema)
    head = f"recording[{path[1]}]" if where else ""
    if where and msg.startswith(head):  # recording[3].speed_rpm: ... -> recording[3] (x.mcap): speed_rpm: ...
        rest = msg[len(head):]
        msg = f"{head}{where}" + (": " + rest[1:] if rest.startswith(".") else rest)
    raise InputError(f"{source}: {msg}")


def load_campaign(path: str | Path) -> Campaign:
    """Read and check a campaign TOML; relative paths are resolved against its folder.

    Raises
    ------
    InputError
        One line naming the file, the entry and the field (unknown key, wrong type, a glob
        that matches nothing, a recording listed twice).
    """
    from rigpipe.fsutil import read_toml

    path = Path(path)
    table = read_toml(path)
    _validate(table, str(path))
    base = path.resolve().parent
    head = table.get("campaign", {})
    entries: list[Entry] = []
    for i, rec in enumerate(table["recording"]):
        src = f"{path}: recording[{i}]"
        tags = {k: v for k, v in rec.items() if k not in RESERVED}
        rig = (base / rec["rig"]) if "rig" in rec else None
        pattern = rec["path"]
        full = Path(pattern) if Path(pattern).is_absolute() else base / pattern
        if GLOB_CHARS & set(pattern):
            matches = sorted(Path(p) for p in glob.glob(str(full)) if Path(p).is_file())
            if not matches:
                raise InputError(f"{src} ({pattern}): path: the glob matches no file")
            entries += [Entry(m, src, dict(tags), rig) for m in matches]
        else:
            entries.append(Entry(full, src, tags, rig))
    return Campaign(entries, name=str(head.get("name", "")), baseline=head.get("baseline"),
                    conditions=tuple(head.get("conditions", ())), sources=(str(path),))


def collect(inputs: list[str | Path]) -> Campaign:
    """The campaign of the command line's inputs: campaign TOML files, recordings and globs.

    Raises
    ------
    InputError
        No input, a glob matching nothing, two campaign files disagreeing on the baseline,
        or one recording listed twice.
    """
    if not inputs:
        raise InputError("campaign: no recordings given (paths, globs or a campaign .toml)")
    entries: list[Entry] = []
    name, baseline, conditions, sources = "", None, [], []
    for raw in inputs:
        s = str(raw)
        if s.lower().endswith(".toml"):
            c = load_campaign(s)
            entries += c.entries
            name = name or c.name
            if c.baseline is not None:
                if baseline is not None and baseline != c.baseline:
                    raise InputError(f"{s}: campaign.baseline {c.baseline!r} differs from {baseline!r} of "
                                     f"{sources[0]}; choose one with --baseline")
                baseline = c.baseline
            conditions += [k for k in c.conditions if k not in conditions]
            sources += c.sources
        elif GLOB_CHARS & set(s):
            matches = sorted(Path(p) for p in glob.glob(s) if Path(p).is_file())
            if not matches:
                raise InputError(f"{s}: the glob matches no file")
            entries += [Entry(m, "command line") for m in matches]
        else:
            entries.append(Entry(Path(s), "command line"))
    seen: dict[Path, Entry] = {}
    for e in entries:
        key = e.input.resolve()
        if key in seen:
            raise InputError(f"{e.input}: listed twice ({seen[key].source} and {e.source}); "
                             "each recording is one row of the campaign")
        seen[key] = e
    return Campaign(entries, name=name, baseline=baseline, conditions=tuple(conditions), sources=tuple(sources))


def _folder_tag(p: Path) -> str:
    return hashlib.sha256(str(p.resolve().parent).encode()).hexdigest()[:8]


def assign_stores(entries: list[Entry], out: str | Path | None = None) -> None:
    """Set each entry's store folder (module docstring): beside the input, or in ``out`` under a
    name no other input of the campaign shares."""
    from rigpipe.ingest_api import default_store_path

    if out is None:
        for e in entries:
            e.store = default_store_path(e.input)
        return
    out = Path(out)
    names = [default_store_path(e.input).name for e in entries]
    count: dict[str, int] = {}
    for n in names:
        count[n.lower()] = count.get(n.lower(), 0) + 1   # case-insensitive file systems too
    for e, n in zip(entries, names):
        if count[n.lower()] > 1:
            stem = n[: -len(".rigpipe")]
            n = f"{stem}-{_folder_tag(e.input)}.rigpipe"
        e.store = out / n
