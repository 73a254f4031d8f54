"""CAN log readers: Vector ASC/BLF, PEAK TRC, candump ``.log``, python-can CSV, ASAM MF4.

A BLF (``.blf``, ``.blf.gz``) is read by rigpipe's vectorised, streaming
reader (:mod:`rigpipe.io.can.blf`, 10–20× python-can's ``BLFReader``), an ASC or
TRC by the vectorised text readers (:mod:`rigpipe.io.can.asc`, :mod:`rigpipe.io.can.trc`);
every other format through python-can's reader for it (the classes behind
``can.LogReader``; ``.gz`` variants through :mod:`gzip`, as ``can.LogReader``
does). Either way the frames become a :class:`~rigpipe.io.can.frames.FrameArrays`,
decoded with the rig's databases (:mod:`rigpipe.io.can.decode`) into
``RawChannel`` objects for the store (a BLF batch by batch:
:class:`~rigpipe.io.can.channels.CanDecodeStream`).

Time is kept exact in int64 ns where the format allows: python-can adds a
float64 epoch start to every timestamp, and float64 epoch seconds have a
resolution of ≈ 238 ns today. The readers below make python-can return
*relative* seconds (small floats, exact to well under 1 ns) and add the
file's start time as an integer:

========  =========================================  ==============================
format    timestamps in the file                     time_ns
========  =========================================  ==============================
BLF       int ticks (1 ns or 10 µs) + SYSTEMTIME ms  exact
ASC       decimal s from the ``date`` line (ms)      exact (start to 1 ms, as UTC)
TRC       decimal ms + ``$STARTTIME`` (days)         exact (start to 1 µs)
candump   decimal epoch s (µs)                       exact (µs quantised)
MF4       float64 s from the header start (ns)       ≤ 1 ns from float64
CSV       python-can ``repr(float)`` epoch s         float64 (≈ 240 ns), flagged
========  =========================================  ==============================

Checks python-can does not make (counted in ``ReadResult.stats``):

* a truncated or corrupt BLF (python-can stops silently or raises
  ``struct.error``): the object structure is walked as it is read and the
  container sizes checked; raises :class:`InputError` naming the byte unless
  ``salvage=True`` (then the complete frames before the break are kept, with a
  warning);
* decompression is bounded (:func:`inflate_limit`, :data:`MAX_BLF_CONTAINER`),
  text lines too (:data:`MAX_LINE`);
* frames whose data is shorter than their DLC (any format; BLF CAN FD objects
  included, whose zero padding python-can adds is cut off) are kept with
  ``length`` = the bytes present and counted (``short_frames``), so the
  signals beyond those bytes are missing rather than zero;
* identifiers beyond 29 bits, bus numbers beyond int16, times beyond int64 ns
  raise :class:`InputError` (with ``salvage``: dropped, counted in ``dropped``);
* classic CAN DLC codes 9..15 mean 8 bytes (ISO 11898-1); python-can maps
  them to 12..64 for text logs and passes raw bytes for BLF. Such frames are
  kept as 8-byte frames and counted (``classic_dlc_over_8``);
* BLF objects python-can skips (markers, LIN, application text, ...) are
  counted per type (``blf["object_types"]``) and reported;
* error and remote frames are counted per bus, and bus load is estimated
  (:func:`~rigpipe.io.can.frames.bus_load`).
"""
from __future__ import annotations

import io
import logging
import re
from datetime import datetime, timezone
from pathlib import Path
from typing import Callable, Iterator

import numpy as np

from rigpipe.errors import InputError
from rigpipe.io.base import RawChannel, Reader, ReadResult, check_input_file, register_reader
from rigpipe.io.can.blf import BATCH_FRAMES, BlfFrames, blf_integrity, read_blf  # noqa: F401  (blf_integrity re-exported)
from rigpipe.io.can.frames import MAX_DATA, FrameArrays, bus_load
from rigpipe.io.can.inflate import (  # noqa: F401  (re-exported: tests and callers import them here)
    INFLATE_FLOOR, MAX_BLF_CONTAINER, MAX_INFLATE_RATIO, _Budget, _BoundedGzip, _GzipBroken, inflate_limit)

TEXT_FORMATS = {".asc", ".trc", ".log", ".csv"}

#: Longest text line of an ASC/TRC/candump/CSV log (a CAN FD line is < 300 characters).
MAX_LINE = 1 << 16
#: Highest bus number FrameArrays holds (int16); BLF stores a uint16.
MAX_CHANNEL = 32767
MAX_ID = 0x1FFFFFFF


# ---------------------------------------------------------------- python-can readers, exact time
def _pc():
    import can.io.asc
    import can.io.blf
    import can.io.canutils
    import can.io.csv
    import can.io.trc

    return can


class _Exact:
    """Mixin state: ``start_ns`` (int or None) and time quantum per format."""

    start_ns: int | None = None
    quantum_ns: int = 1


def _asc_reader_cls():
    can = _pc()

    class ExactASCReader(can.io.asc.ASCReader, _Exact):
        """ASCReader with timestamps relative to the ``date`` line, start as int ns (ms)."""

        def __init__(self, file, **kw):
            super().__init__(file, base="hex", relative_timestamp=True)

        def _extract_header(self):
            super()._extract_header()
            try:
                local = self._datetime_to_timestamp(self.date)
                wall = datetime.fromtimestamp(local).replace(tzinfo=timezone.utc)
                self.start_ns = int(round(wall.timestamp() * 1000)) * 1_000_000
            except (ValueError, TypeError, AttributeError, OverflowError, OSError):
                self.start_ns = None

    return ExactASCReader


def _trc_reader_cls():
    can = _pc()

    class ExactTRCReader(can.io.trc.TRCReader, _Exact):
        """TRCReader with offsets relative to ``$STARTTIME``; start as int ns (µs)."""

        def _extract_header(self):
            line = super()._extract_header()
            st = self._start_time
            self.start_ns = int(round(st * 1e6)) * 1000 if st else None
            self._start_time = 0.0
            return line

    return ExactTRCReader


def _mf4_reader_cls():
    import can.io.mf4

    class ExactMF4Reader(can.io.mf4.MF4Reader, _Exact):
        """MF4Reader with times relative to the MDF header start (int ns).

        ``channel_base``: what to add to the stored ``BusChannel``. ASAM MDF bus logging
        numbers buses from 1, and so does rigpipe; python-can's ``MF4Writer`` (and so
        ``can.logconvert``) stores python-can's own 0-based channel numbers as they are.
        A file written by it (asammdf's ``amdf`` program id with exactly python-can's
        three groups ``CAN_DataFrame``/``CAN_ErrorFrame``/``CAN_RemoteFrame`` and an
        unnamed bus source) is therefore read 0-based; so is any file holding a bus
        channel 0, which ASAM numbering does not have (decided in :func:`assemble_frames`).
        """

        def __init__(self, file, **kw):
            super().__init__(file, **kw)
            st = self._mdf.header.start_time
            epoch = datetime(1970, 1, 1, tzinfo=timezone.utc)
            if st.tzinfo is None:
                st = st.replace(tzinfo=timezone.utc)
            d = st - epoch
            self.start_ns = (d.days * 86400 + d.seconds) * 1_000_000_000 + d.microseconds * 1000
            self._start_timestamp = 0.0
            self.channel_base = 1 if _written_by_python_can(self._mdf) else 0

    return ExactMF4Reader


def _written_by_python_can(mdf) -> bool:
    """An MF4 written by python-can's ``MF4Writer`` (0-based bus channels)."""
    try:
        if not bytes(mdf.identification.program_identification).startswith(b"amdf"):
            return False
        firsts = []
        for g in mdf.groups:
            src = g.channel_group.acq_source
            if src is not None and (src.name or src.path):
                return False
            names = [c.name for c in g.channels]
            firsts.append(next((n for n in names if n in ("CAN_DataFrame", "CAN_ErrorFrame", "CAN_RemoteFrame")), None))
        return sorted(map(str, firsts)) == ["CAN_DataFrame", "CAN_ErrorFrame", "CAN_RemoteFrame"]
    except (AttributeError, TypeError):
        return False


class _Position:
    """Bytes of the input consumed so far (for progress bars), whatever the reader does with the file."""

    def __init__(self, raw):
        self.raw = raw           # the underlying binary file (compressed bytes for .gz)

    def __call__(self) -> int:
        try:
            return int(self.raw.tell())
        except (OSError, ValueError):
            return 0


_NONBLANK = re.compile(r"[^\n]*\S[^\n]*\n?")


class _Lines:
    """Line iterator over a text file for python-can's text readers (they only iterate and close).

    Reads 1 MiB blocks and hands python-can only the non-blank lines (python-can skips
    blank ones anyway; here a run of them costs no Python step per line, so a bomb of
    newlines is bounded in time too). ``lineno`` is the line python-can got last. A line
    longer than :data:`MAX_LINE` characters is refused before it is held in memory (a
    gzip bomb of zeros is one endless line).
    """

    def __init__(self, f, path: Path):
        self._f = f
        self._path = path
        self.lineno = 0
        self._seen = 0              # newlines before the pending block
        self._tail = ""
        self._pending: list = []
        self._eof = False

    def __iter__(self):
        return self

    def _too_long(self, lineno: int):
        return InputError(f"{self._path}:{lineno}: line longer than {MAX_LINE:,} characters (not a CAN log line)")

    def _fill(self) -> None:
        while not self._pending and not self._eof:
            try:
                chunk = self._f.read(1 << 20)
            except _GzipBroken as exc:
                raise _GzipBroken(f"line {self._seen + 1}: {exc}") from None
            if not chunk:
                try:
                    _BoundedGzip.check(getattr(self._f, "buffer", None))
                except _GzipBroken as exc:
                    raise _GzipBroken(f"line {self._seen + 1}: {exc}") from None
                self._eof = True
                body, self._tail = self._tail, ""
            else:
                data = self._tail + chunk if self._tail else chunk
                cut = data.rfind("\n") + 1
                body, self._tail = data[:cut], data[cut:]
                if len(self._tail) > MAX_LINE:
                    raise self._too_long(self._seen + body.count("\n") + 1)
            seen, prev, out = self._seen, 0, []
            for m in _NONBLANK.finditer(body):
                seen += body.count("\n", prev, m.start())
                prev = m.start()
                line = m.group()
                if len(line) > MAX_LINE:
                    raise self._too_long(seen + 1)
                out.append((seen + 1, line))
            self._seen += body.count("\n")
            self._pending = out[::-1]

    def __next__(self) -> str:
        if not self._pending:
            self._fill()
            if not self._pending:
                raise StopIteration
        self.lineno, line = self._pending.pop()
        return line

    def readline(self, *_) -> str:
        try:
            return next(self)
        except StopIteration:
            return ""

    def close(self) -> None:
        self._f.close()

    @property
    def closed(self) -> bool:
        return self._f.closed


def _open_python_can(path: Path, key: str):
    """python-can reader for the suffix ``key`` (``.asc`` …), ``.gz`` decompressed on the fly.

    The file is opened here so that the position in the (compressed) input can be
    reported to a progress bar: ``reader.rigpipe_position()`` gives bytes consumed.
    A ``.gz`` stream is bounded by :func:`inflate_limit`.
    """
    can = _pc()
    gz = path.name.lower().endswith(".gz")
    raw = open(path, "rb")
    pos = _Position(raw)
    try:
        binary = io.BufferedReader(_BoundedGzip(raw, _Budget(path, path.stat().st_size))) if gz else raw
        lines = None
        if key == ".mf4":
            src = io.BytesIO(binary.read())
            raw.close()
        else:
            src = lines = _Lines(io.TextIOWrapper(binary, encoding="utf-8", errors="replace", newline=None), path)
        reader = _make_reader(can, key, src, path)
    except BaseException:
        raw.close()
        raise
    reader.rigpipe_position = pos
    reader.rigpipe_lines = lines
    return reader


def _make_reader(can, key: str, src, path: Path):
    if key == ".asc":
        return _asc_reader_cls()(src)
    if key == ".trc":
        return _trc_reader_cls()(src)
    if key == ".mf4":
        return _mf4_reader_cls()(src)
    if key == ".log":
        r = can.io.canutils.CanutilsLogReader(src)
        r.start_ns, r.quantum_ns = None, 1000
        return r
    if key == ".csv":
        r = can.io.csv.CSVReader(src)
        r.start_ns, r.quantum_ns = None, 1
        return r
    raise InputError(f"{path}: unsupported CAN log type {key!r}")


# ---------------------------------------------------------------- frames
class _LogCapture(logging.Handler):
    """Collects python-can's warnings ("Failed to parse message ...") so skipped lines are counted."""

    #: warnings in a row without a frame read in between after which python-can is taken to be stuck
    #: (its BLF loop never advances past an object of size 0 with an unknown header version)
    STUCK = 10_000

    def __init__(self, rows: list | None = None):
        super().__init__(level=logging.WARNING)
        self.records: list[str] = []
        self.count = 0
        self._rows, self._seen, self._run = rows, -1, 0

    def emit(self, record: logging.LogRecord) -> None:
        self.count += 1
        if len(self.records) < 10_000:
            self.records.append(" ".join(record.getMessage().split())[:200])
        if self._rows is not None:
            n = len(self._rows)
            self._run = self._run + 1 if n == self._seen else 1
            self._seen = n
            if self._run > self.STUCK:
                raise _PythonCanStuck(f"python-can repeated '{' '.join(record.getMessage().split())[:80]}' "
                                      f"{self.STUCK:,} times without reading a frame (an object it cannot step over)")


class _PythonCanStuck(Exception):
    """python-can's reader loops on a malformed object (raised from its own logging call)."""


def _channel_number(ch, key: str, names: dict, base: int) -> int:
    """python-can's channel → rigpipe's 1-based bus (0 = unknown).

    ``base`` is added to integer channels (1 where python-can numbers from 0: BLF, ASC,
    candump ``0``, MF4 written by python-can). A python-can CSV has no channel column:
    it is one bus, bus 1.
    """
    if ch is None:
        return 1 if key == ".csv" else 0
    if isinstance(ch, str):
        if ch not in names:
            m = re.search(r"(\d+)$", ch)
            names[ch] = int(m.group(1)) + 1 if m else len(names) + 1
        return names[ch]
    v = int(ch) + base
    return v if -(1 << 62) < v < (1 << 62) else -(1 << 62)      # flagged as out of range by assemble_frames


def _int_column(col: np.ndarray) -> np.ndarray:
    """An object column of Python ints as int64; values beyond int64 become -1 (flagged by the caller)."""
    try:
        return col.astype(np.int64)
    except (OverflowError, TypeError, ValueError):
        return np.fromiter((int(x) if isinstance(x, (int, np.integer)) and -(1 << 63) <= x < (1 << 63) else -1
                            for x in col.tolist()), np.int64, col.size)


def _find_text_line(path: Path, needle: str) -> int | None:
    """First line of a (possibly gzipped) text log containing ``needle`` (case-insensitive), bounded."""
    needle = needle.lower()
    try:
        with open(path, "rb") as raw:
            gz = path.name.lower().endswith(".gz")
            binary = io.BufferedReader(_BoundedGzip(raw, _Budget(path, path.stat().st_size))) if gz else raw
            for i, line in enumerate(io.TextIOWrapper(binary, encoding="utf-8", errors="replace"), 1):
                if needle in line[:MAX_LINE].lower():
                    return i
    except (InputError, _GzipBroken, OSError):
        return None
    return None


def assemble_frames(rows: list[tuple], datas: list, key: str, names: dict, base: int,
              path: Path | None = None, salvage: bool = False):
    """Columns of python-can messages → FrameArrays (vectorised), with the DLC checks.

    Frames whose identifier does not fit 29 bits, whose bus number does not fit int16 or
    whose time is not a finite number of seconds within ±9.2·10⁹ are an InputError (the
    file, line or frame, and the value), or with ``salvage`` dropped and counted.

    Returns ``frames, float seconds, short_frames, examples, classic_dlc_over_8, dropped``.
    """
    n = len(rows)
    if n == 0:
        return FrameArrays.empty(), np.zeros(0), 0, [], 0, {}
    arr = np.empty((n, 8), dtype=object)       # one C-level pass over the tuples (zip(*rows) is 3× slower)
    arr[:] = rows
    t = arr[:, 0].astype(np.float64)
    ids64 = _int_column(arr[:, 1])
    ext = arr[:, 2].astype(bool)
    fd = arr[:, 3].astype(bool)
    rtr = arr[:, 4].astype(bool)
    err = arr[:, 5].astype(bool)
    lens = np.fromiter(map(len, datas), np.int64, n)
    dcol = arr[:, 6]
    none = dcol == None  # noqa: E711 - elementwise on an object array
    if none.any():
        dcol = dcol.copy()
        dcol[none] = 0
    dlc = np.clip(_int_column(dcol), 0, 1 << 16)
    chans = arr[:, 7]
    uniq = set(chans.tolist())
    if key == ".mf4" and 0 in uniq:
        base = 1                           # ASAM numbers buses from 1: a bus channel 0 means 0-based
    cmap = {c: _channel_number(c, key, names, base) for c in sorted(uniq, key=str)}
    ch = np.full(n, cmap[next(iter(uniq))], np.int64) if len(uniq) == 1 \
        else np.fromiter((cmap[c] for c in chans.tolist()), np.int64, n)
    # --- values the arrays cannot hold
    checks = {
        "identifier_over_29_bits": (ids64 < 0) | (ids64 > MAX_ID),
        "bus_number_out_of_range": (ch < 0) | (ch > MAX_CHANNEL),
        "time_out_of_range": ~(np.abs(t) < 9.2e9),
    }
    dropped = {k: int(m.sum()) for k, m in checks.items() if m.any()}
    bad = np.zeros(n, bool)
    for k, m in checks.items():
        if not m.any():
            continue
        i = int(np.flatnonzero(m)[0])
        if k == "identifier_over_29_bits":
            v = arr[i, 1]
            line = _find_text_line(path, f"{int(v):X}") if path is not None and key in TEXT_FORMATS else None
            what = f"identifier 0x{int(v):X} does not fit 29 bits"
        elif k == "bus_number_out_of_range":
            shown = int(ch[i]) if int(ch[i]) != -(1 << 62) else arr[i, 7]
            line, what = None, f"bus (channel) {shown!r} is out of range 0..{MAX_CHANNEL}"
        else:
            line, what = None, f"time stamp {arr[i, 0]!r} s is not a finite time within ±9.2e9 s"
        where = f"{path}:{line}" if line else f"{path}"
        if not salvage:
            raise InputError(f"{where}: frame {i + 1}: {what}"
                             + (f" ({dropped[k]} such frames)" if dropped[k] > 1 else "")
                             + " (pass salvage=True / --salvage to drop such frames)")
        dropped[k + "_example"] = f"{where}: frame {i + 1}: {what}"
        bad |= m
    if bad.any():
        keep0 = ~bad
        idx0 = np.flatnonzero(keep0)
        t, ids64, ext, fd, rtr, err, lens, dlc, ch = (x[keep0] for x in (t, ids64, ext, fd, rtr, err, lens, dlc, ch))
        datas = [datas[i] for i in idx0.tolist()]
        n = int(idx0.size)
    ids = ids64.astype(np.uint32)
    flat = np.frombuffer(b"".join(datas), np.uint8)
    data = np.zeros((n, MAX_DATA), np.uint8)
    if lens.size and np.all(lens == 8):
        data[:, :8] = flat.reshape(n, 8)
    elif flat.size:
        ln = np.minimum(lens, MAX_DATA)
        starts = np.cumsum(lens) - lens
        row = np.repeat(np.arange(n), ln)
        col = np.arange(int(ln.sum())) - np.repeat(np.cumsum(ln) - ln, ln)
        data[row, col] = flat[np.repeat(starts, ln) + col]
    lens = np.minimum(lens, MAX_DATA)
    over8 = ~fd & (dlc > 8)            # classic CAN: DLC codes 9..15 mean 8 bytes (ISO 11898-1;
    dlc[over8] = 8                     # python-can may already have mapped them to 12..64)
    dlc = np.minimum(dlc, MAX_DATA)
    short_m = (lens < dlc) & ~rtr & ~err
    ex = [f"frame {i + 1} id 0x{int(ids[i]):X}: {int(lens[i])} data bytes, DLC {int(dlc[i])}"
          for i in np.flatnonzero(short_m)[:5]]
    frames = FrameArrays(time_ns=np.zeros(n, np.int64), arbitration_id=ids, is_extended=ext,
                         is_fd=fd, is_remote=rtr, is_error=err, dlc=dlc.astype(np.uint8),
                         length=lens.astype(np.uint8), data=data, channel=ch.astype(np.int16))
    return frames, t, int(short_m.sum()), ex, int(over8.sum()), dropped


def read_frames(path: str | Path, *, salvage: bool = False,
                progress: Callable[[int, int], None] | None = None) -> tuple[FrameArrays, dict]:
    """All frames of a CAN log as :class:`FrameArrays`, plus a report.

    Parameters
    ----------
    path : .asc .blf .trc .log .csv .mf4, or any of them ``.gz``.
    salvage : keep the frames before the break of a truncated BLF, or before a frame
        python-can cannot parse, instead of raising.
    progress : called as ``progress(bytes_read, file_size)`` every 65536 frames and at the end.

    Returns
    -------
    frames, report — report keys: ``format``, ``frames``, ``short_frames``
    (frames carrying fewer data bytes than their DLC announces, every format: kept with
    ``length`` = the bytes present, so signals beyond them are missing, not zero),
    ``short_examples``, ``classic_dlc_over_8``, ``error_frames``, ``remote_frames``,
    ``time_exact``, ``channels`` (name → number for candump), ``blf`` (integrity),
    ``dropped`` (frames whose identifier, bus or time cannot be held; only with ``salvage``).
    """
    path = check_input_file(path, "a CAN log")
    sfx = [s.lower() for s in path.suffixes]
    key = sfx[-2] if len(sfx) >= 2 and sfx[-1] == ".gz" else (sfx[-1] if sfx else "")
    report: dict = {"format": key.lstrip("."), "warnings": []}
    if key == ".blf":        # the vectorised reader (rigpipe.io.can.blf), .blf.gz included
        return read_blf(path, salvage=salvage, progress=progress)
    if key == ".asc":        # the vectorised text reader (rigpipe.io.can.asc), .asc.gz included
        from rigpipe.io.can.asc import read_asc

        return read_asc(path, salvage=salvage, progress=progress)
    if key == ".trc":        # the vectorised text reader (rigpipe.io.can.trc), .trc.gz included
        from rigpipe.io.can.trc import read_trc

        return read_trc(path, salvage=salvage, progress=progress)
    try:
        reader = _open_python_can(path, key)
    except InputError:
        raise
    except Exception as exc:  # python-can raises its own parse errors, ValueError, struct.error...
        raise InputError(f"{path}: cannot open {key} CAN log: {' '.join(str(exc).split()) or type(exc).__name__}") from None
    rows: list[tuple] = []
    logged = _LogCapture(rows)
    logging.getLogger("can").addHandler(logged)
    datas: list = []
    names: dict = {}
    try:
        app, dapp = rows.append, datas.append
        if progress is None:
            for m in reader:        # the only per-frame Python: two appends
                app((m.timestamp, m.arbitration_id, m.is_extended_id, m.is_fd, m.is_remote_frame,
                     m.is_error_frame, m.dlc, m.channel))
                dapp(m.data)
        else:
            size = path.stat().st_size
            where = getattr(reader, "rigpipe_position", lambda: 0)
            for i, m in enumerate(reader, 1):
                app((m.timestamp, m.arbitration_id, m.is_extended_id, m.is_fd, m.is_remote_frame,
                     m.is_error_frame, m.dlc, m.channel))
                dapp(m.data)
                if not i % 65536:
                    progress(min(where(), size), size)
            progress(size, size)
    except InputError:
        raise
    except Exception as exc:
        lines = getattr(reader, "rigpipe_lines", None)
        at = f"line {lines.lineno}, " if lines is not None and not isinstance(exc, _GzipBroken) else ""
        what = f"cannot read frame {len(rows) + 1}: {at}{' '.join(str(exc).split())[:300] or type(exc).__name__}"
        if not salvage:
            raise InputError(f"{path}: {what} (pass salvage=True / --salvage to keep the "
                             f"{len(rows)} frames before it)") from None
        report["warnings"].append(f"{path.name}: {what}; the {len(rows)} frames before it kept (salvage)")
        report["broken_at_frame"] = len(rows) + 1
    finally:
        logging.getLogger("can").removeHandler(logged)
        try:
            reader.stop()
        except Exception:
            pass
        pos = getattr(reader, "rigpipe_position", None)
        if pos is not None:
            pos.raw.close()           # a GzipFile does not close the file it was given
    if logged.records:
        report["unparsed_lines"] = logged.count
        report["unparsed_examples"] = logged.records[:5]
        report["warnings"].append(f"{path.name}: python-can skipped {logged.count} line(s)/object(s) it "
                                  f"could not parse (e.g. {logged.records[0]})")
    start_ns = getattr(reader, "start_ns", None)
    q = int(getattr(reader, "quantum_ns", 1))
    base = 1 if key in (".asc", ".log") else int(getattr(reader, "channel_base", 0))
    frames, t, short, short_ex, dlc_over_8, dropped = assemble_frames(rows, datas, key, names, base, path, salvage)
    del rows, datas
    if dropped:
        report["dropped"] = dropped
        n_drop = sum(v for k, v in dropped.items() if not k.endswith("_example"))
        report["warnings"].append(f"{path.name}: {n_drop} frame(s) dropped whose identifier, bus or time cannot be "
                                  f"held (salvage; e.g. {next(v for k, v in dropped.items() if k.endswith('_example'))})")
    if key == ".asc" and getattr(reader, "timestamps_format", None) == "relative":
        t = np.cumsum(t)     # "timestamps relative": each line is the delta to the previous one
    if q > 1:   # epoch float with µs text resolution: round to the quantum, exact
        rel = np.round(t * (1e9 / q)).astype(np.int64) * q
    else:
        rel = np.round(t * 1e9).astype(np.int64)
    frames.absolute = start_ns is not None or key in (".log", ".csv")
    lo, hi = (int(rel.min()), int(rel.max())) if rel.size else (0, 0)
    if start_ns and not (-(1 << 63) < int(start_ns) + lo and int(start_ns) + hi < (1 << 63)):
        raise InputError(f"{path}: the file's start time ({int(start_ns) / 1e9:.6g} s since 1970) plus the "
                         f"frame times is beyond int64 ns (years 1678..2262)")
    frames.time_ns = rel + (start_ns or 0)
    frames.meta = {"path": str(path), "format": key.lstrip(".")}
    report.update({
        "frames": len(frames),
        "short_frames": short,
        "short_examples": short_ex,
        "classic_dlc_over_8": dlc_over_8,
        "error_frames": int(frames.is_error.sum()),
        "remote_frames": int(frames.is_remote.sum()),
        "time_exact": key != ".csv",
        "absolute_time": frames.absolute,
    })
    if not len(frames) and report.get("broken_at_frame"):
        why = report["warnings"][-1]
        raise InputError(f"{path}: no frame could be read before the break ({why})")
    if names:
        report["channels"] = dict(names)
    if key == ".csv" and len(frames):
        report["warnings"].append(f"{path.name}: python-can CSV holds float epoch seconds; times are good to "
                                  f"about 0.24 µs, not to the ns")
    if short:
        report["warnings"].append(f"{path.name}: {short} frame(s) carry fewer data bytes than their DLC "
                                  f"(e.g. {short_ex[0]}); signals beyond the bytes present are missing")
    if key == ".csv" and len(frames):
        report["warnings"].append(f"{path.name}: a python-can CSV has no channel column; all its frames are "
                                  f"bus 1")
    return frames, report


# ---------------------------------------------------------------- Reader
@register_reader(".asc", ".blf", ".trc", ".log", ".csv", ".mf4",
                 ".asc.gz", ".blf.gz", ".trc.gz", ".log.gz", ".csv.gz", ".mf4.gz")
class CanLogReader(Reader):
    """A CAN log decoded through the rig's databases into ``RawChannel`` objects.

    Formats without attachments take the rig description from
    ``<stem>.rig.toml`` beside the log (``run.blf`` → ``run.rig.toml``; else
    ``run.can.rig.toml``, the name ``rigpipe synth --can`` gives it).
    """

    def rig_toml_candidates(self) -> tuple[Path, Path]:
        """``<stem>.rig.toml`` and ``<stem>.can.rig.toml`` beside the log (``.gz`` stripped first)."""
        name = self.path.name
        low = name.lower()
        for s in (".gz",):
            if low.endswith(s):
                name, low = name[: -len(s)], low[: -len(s)]
        stem = name.rsplit(".", 1)[0]
        # the second as ``rigpipe synth --can`` writes it
        return self.path.with_name(stem + ".rig.toml"), self.path.with_name(stem + ".can.rig.toml")

    def rig_toml_path(self) -> Path:
        p, alt = self.rig_toml_candidates()
        return alt if not p.exists() and alt.exists() else p

    def rig_toml_lookup(self) -> str:
        p, alt = self.rig_toml_candidates()
        return f"looked for {p.name} and {alt.name} beside the log"

    def read_rig_toml(self) -> str | None:
        p = self.rig_toml_path()
        return p.read_text(encoding="utf-8") if p.exists() else None

    #: samples per RawChannel fragment handed on by :meth:`iter_blocks`
    FRAGMENT_SAMPLES = 1 << 18
    #: most frames per decoded batch of a BLF (rigpipe.io.can.blf.BATCH_FRAMES)
    BATCH_FRAMES = BATCH_FRAMES

    def _stream_cls(self):
        """The streaming batch reader for this log (BLF, ASC), or None (read whole by read_frames)."""
        low = self.path.name.lower()
        if low.endswith((".blf", ".blf.gz")):
            return BlfFrames
        if low.endswith((".asc", ".asc.gz")):
            from rigpipe.io.can.asc import AscFrames

            return AscFrames
        if low.endswith((".trc", ".trc.gz")):
            from rigpipe.io.can.trc import TrcFrames

            return TrcFrames
        return None

    def read(self, rig, *, salvage: bool = False, progress=None) -> ReadResult:
        """Whole channels. A BLF, ASC or TRC is decoded batch by batch as it is read (the frames of the whole
        file are never held, only the sensors' decoded samples); other formats through
        :func:`read_frames`."""
        from rigpipe.io.can.channels import CanDecodeStream, channels_from_frames

        kw = dict(source=str(self.path), rig_toml=self.read_rig_toml(), salvage=salvage)
        cls = self._stream_cls()
        if cls is not None:
            stream = CanDecodeStream(rig, rig_dir=self.rig_toml_path().parent, report={})
            frames = cls(self.path, salvage=salvage, progress=progress, batch_frames=self.BATCH_FRAMES)
            for batch in frames:
                stream.feed(batch)
            return stream.channels(frames.report, **kw)
        frames, report = read_frames(self.path, salvage=salvage, progress=progress)
        return channels_from_frames(frames, rig, report, rig_dir=self.rig_toml_path().parent, **kw)

    def iter_blocks(self, rig, *, salvage: bool = False, progress=None) -> Iterator[RawChannel]:
        """The channels as fragments of at most :attr:`FRAGMENT_SAMPLES` samples, each channel's in
        time order per bus, after the log is decoded (BLF: batch by batch, see :meth:`read`).

        The sensors' clocks (device time stamps, SYNC counters) are fitted over the whole
        channel, so fragments are handed on once every batch is decoded; :attr:`read_info`
        then holds the warnings, unknown identifiers and stats (``channels`` empty).
        """
        res = self.read(rig, salvage=salvage, progress=progress)
        chans, res.channels = res.channels, []
        self.read_info = res
        chans.reverse()
        step = self.FRAGMENT_SAMPLES
        while chans:                   # handed on one by one, so the consumer can free each
            ch = chans.pop()
            n = int(ch.time_ns.size)
            for a in range(0, max(n, 1), step):
                sl = slice(a, a + step)
                yield RawChannel(name=ch.name, kind=ch.kind, time_ns=ch.time_ns[sl],
                                 columns={k: v[sl] for k, v in ch.columns.items()}, unit=ch.unit, meta=ch.meta,
                                 blocks=None if ch.blocks is None else ch.blocks[sl])


# ---------------------------------------------------------------- info
def can_info(path: str | Path, databases=None, *, bitrate: float = 500_000.0, salvage: bool = True) -> dict:
    """What a CAN log holds: identifiers with counts and rates, buses with load and error frames.

    Parameters
    ----------
    path : a CAN log (any registered suffix).
    databases : database paths to name the identifiers (default: the ``[can] databases`` of
        ``<stem>.rig.toml`` beside the log, if there is one).
    bitrate : nominal bit rate for the bus-load estimate, bit/s.
    salvage : read a truncated BLF up to the break (reported) instead of raising.

    Returns
    -------
    JSON-able dict: ``path``, ``format``, ``frames``, ``time_span_ns``, ``absolute_time``,
    ``buses`` (per bus: frames, error/remote frames, bus load), ``ids`` (per identifier:
    ``id``, ``bus``, ``frames``, ``rate_hz``, ``lengths``, ``message`` or None), ``report``
    (the reader's counts: short frames, truncation, ...), ``databases``.
    """
    from rigpipe.io.can.database import load_databases
    from rigpipe.io.can.decode import id_label

    path = Path(path)
    frames, report = read_frames(path, salvage=salvage)
    db = None
    db_paths: list = []
    if databases:
        db_paths = [Path(p) for p in databases]
    else:
        reader = CanLogReader(path)
        toml = reader.read_rig_toml()
        if toml is not None:
            from rigpipe.io.can.channels import database_paths
            from rigpipe.rig import parse_rig

            rig = parse_rig(toml, str(reader.rig_toml_path()), base_dir=reader.rig_toml_path().parent)
            db_paths = database_paths(rig, reader.rig_toml_path().parent)
    if db_paths:
        db = load_databases(db_paths)
    ids = []
    data = ~frames.is_error & ~frames.is_remote
    if len(frames):
        key = (frames.arbitration_id.astype(np.int64) | (frames.is_extended.astype(np.int64) << 32)
               | (frames.channel.astype(np.int64) << 40))
        uk, inv, cnt = np.unique(np.where(data, key, -1), return_inverse=True, return_counts=True)
        order = np.argsort(inv.ravel(), kind="stable")
        starts = np.concatenate([[0], np.cumsum(cnt)[:-1]])
        ts = frames.time_ns[order]
        tmin = np.minimum.reduceat(ts, starts)
        tmax = np.maximum.reduceat(ts, starts)
        lens = frames.length[order]
        for j, (k, c) in enumerate(zip(uk.tolist(), cnt.tolist())):
            if k < 0:
                continue
            arb, ext, bus = k & 0xFFFFFFFF, bool((k >> 32) & 1), int(k >> 40)
            sel = slice(int(starts[j]), int(starts[j]) + c)
            span = (int(tmax[j]) - int(tmin[j])) * 1e-9
            msg = None
            if db is not None:
                from rigpipe.io.can.database import j1939_pgn

                m = db.by_id.get((arb, ext)) or (db.by_pgn.get(int(j1939_pgn(np.array([arb]))[0])) if ext else None)
                msg = None if m is None else m.name
            ids.append({"id": id_label(arb, ext), "bus": bus, "frames": int(c),
                        "rate_hz": (c - 1) / span if span > 0 else None,
                        "lengths": [int(x) for x in np.unique(lens[sel])], "message": msg})
        ids.sort(key=lambda r: (r["bus"], -r["frames"]))
    return {
        "path": str(path), "format": report["format"], "frames": len(frames),
        "time_span_ns": [int(frames.time_ns.min()), int(frames.time_ns.max())] if len(frames) else None,
        "absolute_time": frames.absolute,
        "buses": {str(k): v for k, v in bus_load(frames, bitrate).items()},
        "ids": ids,
        "report": {k: v for k, v in report.items() if k not in ("frames", "format")},
        "databases": [str(p) for p in db_paths],
    }
