"""Reader interface and registry, in the shape of python-can's ``can/io``.

A reader turns one recording file into decoded, *uncleaned* channel arrays plus
the rig description that travelled with it. Clean-up (sorting, duplicates,
rollover, gaps) is the store's job, so every format gets the same treatment.

Registering a reader::

    @register_reader(".mcap")
    class McapReader(Reader):
        ...

``open_reader(path)`` picks the reader by suffix (``.gz`` variants included).
"""
from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, ClassVar, Iterable, Iterator

import numpy as np

from rigpipe.errors import InputError


@dataclass
class RawChannel:
    """One sensor's decoded stream, before clean-up.

    Attributes
    ----------
    name : str
        The rig sensor name.
    kind : str
        ``encoder_edges`` (edge counter ticks), ``encoder_position`` (sampled counts
        or angle), ``accelerometer``, ``displacement``, ``torque``, ``speed``, ``scalar``.
    time_ns : int64 array
        Sample times in ns on the chosen clock (device clock preferred).
    columns : dict of name -> array
        Value columns. Conventions: ``value`` for scalar streams (in ``unit``);
        ``x``/``y``/``z`` for 3-axis; for ``encoder_edges``: ``tick`` (int64 counter
        ticks, possibly wrapped) and ``edge_index`` (int64); for
        ``encoder_position``: ``count`` (int64, possibly wrapped) or ``angle_rad``.
    unit : str
        Unit of the value columns as recorded (e.g. ``V``, ``m/s^2``, ``g``, ``count``).
    meta : dict
        Calibration and source details (lines_per_rev, counter_clock_hz,
        counter_range, nominal_rate_hz, topic, ...). Goes to Parquet metadata.
    blocks : int64 array or None
        Block sequence numbers / first-edge indices, for dropped-block detection.
    """

    name: str
    kind: str
    time_ns: np.ndarray
    columns: dict[str, np.ndarray]
    unit: str = ""
    meta: dict[str, Any] = field(default_factory=dict)
    blocks: np.ndarray | None = None


@dataclass
class ReadResult:
    """What a reader returns for a whole file."""

    channels: list[RawChannel]
    rig_toml: str | None = None            # embedded rig description text, if any
    warnings: list[str] = field(default_factory=list)
    unknown: dict[str, int] = field(default_factory=dict)  # unmapped topic/ID -> message count
    stats: dict[str, Any] = field(default_factory=dict)    # format-specific (bus load, salvage...)


class Reader:
    """Base class. Subclasses set ``suffixes`` and implement :meth:`read` (whole channels) and,
    to stream, :meth:`iter_blocks` (fragments; then :meth:`read` can be :func:`assemble_channels`
    over them)."""

    suffixes: ClassVar[tuple[str, ...]] = ()
    #: After :meth:`iter_blocks` is exhausted: rig_toml, warnings, unknown, stats (``channels`` empty).
    read_info: ReadResult | None = None

    def __init__(self, path: str | Path):
        self.path = Path(path)

    def read_rig_toml(self) -> str | None:
        """The rig description embedded in the file, or None."""
        return None

    def rig_toml_lookup(self) -> str:
        """Where :meth:`read_rig_toml` looks, for the message when it finds nothing."""
        return "the file carries none"

    def read(self, rig, *, salvage: bool = False, progress: Callable[[int, int], None] | None = None) -> ReadResult:
        """Decode the channels the rig description maps. Unknown streams are counted."""
        raise NotImplementedError

    def iter_blocks(self, rig, *, salvage: bool = False,
                    progress: Callable[[int, int], None] | None = None) -> Iterator[RawChannel]:
        """The channels as RawChannel *fragments* in file order: a channel's fragments in arrival
        order, each a contiguous piece of its stream (not necessarily sorted; ``blocks`` = the
        fragment's block sequence numbers). Once exhausted, :attr:`read_info` holds the rest of
        the :class:`ReadResult` (``channels=[]``). Default: the whole channels of :meth:`read`,
        one fragment each."""
        res = self.read(rig, salvage=salvage, progress=progress)
        chans, res.channels = res.channels, []
        self.read_info = res
        chans.reverse()
        while chans:                     # handed on one by one, so the consumer can free each
            yield chans.pop()


def assemble_channels(fragments: Iterable[RawChannel], order: list[str] | None = None) -> list[RawChannel]:
    """Whole channels from fragments (concatenated in arrival order; kind and unit of the first,
    meta of the last fragment), in ``order`` (names without fragments left out), else in the order
    of first appearance."""
    groups: dict[str, list[RawChannel]] = {}
    for f in fragments:
        groups.setdefault(f.name, []).append(f)
    names = [n for n in (order or []) if n in groups] + [n for n in groups if n not in (order or [])]
    out = []
    for name in names:
        fs = groups.pop(name)
        f0 = fs[0]
        if len(fs) == 1:
            out.append(f0)
            continue
        blocks = None
        if any(f.blocks is not None for f in fs):
            blocks = np.concatenate([np.asarray(f.blocks if f.blocks is not None else [], np.int64) for f in fs])
        out.append(RawChannel(name, f0.kind, np.concatenate([f.time_ns for f in fs]),
                              {k: np.concatenate([f.columns[k] for f in fs]) for k in f0.columns}, f0.unit,
                              fs[-1].meta, blocks))
        del fs
    return out


_REGISTRY: dict[str, type[Reader]] = {}


def register_reader(*suffixes: str):
    """Class decorator registering a reader for file suffixes (lower case, with dot)."""

    def deco(cls: type[Reader]) -> type[Reader]:
        cls.suffixes = tuple(suffixes)
        for s in suffixes:
            _REGISTRY[s.lower()] = cls
        return cls

    return deco


def _suffix_key(path: Path) -> str:
    sfx = [s.lower() for s in path.suffixes]
    if len(sfx) >= 2 and sfx[-1] == ".gz":
        return "".join(sfx[-2:])
    return sfx[-1] if sfx else ""


def reader_class(path: str | Path) -> type[Reader]:
    """The registered reader class for ``path`` (by suffix)."""
    _load_builtin_readers()
    path = Path(path)
    key = _suffix_key(path)
    cls = _REGISTRY.get(key)
    if cls is None:
        known = ", ".join(sorted(_REGISTRY)) or "none"
        raise InputError(f"{path}: unsupported file type {key or '(no suffix)'!r} (known: {known})")
    return cls


def check_input_file(path: str | Path, what: str = "a recording file") -> Path:
    """``path`` as a Path; InputError (one line) when it does not exist or is a directory."""
    path = Path(path)
    if not path.exists():
        raise InputError(f"{path}: no such file")
    if path.is_dir():
        raise InputError(f"{path}: is a directory, expected {what}")
    return path


def open_reader(path: str | Path) -> Reader:
    path = check_input_file(path)
    return reader_class(path)(path)


# Modules that register readers on import. Add yours here.
BUILTIN_READER_MODULES = [
    "rigpipe.io.mcap_reader",
    "rigpipe.io.can.readers",
]
_loaded = False


def import_plugin_modules(names: list[str]) -> None:
    """Import the modules that register readers or decoders (on import)."""
    import importlib

    for name in names:
        importlib.import_module(name)


def _load_builtin_readers() -> None:
    global _loaded
    if _loaded:
        return
    import_plugin_modules(BUILTIN_READER_MODULES)
    _loaded = True
