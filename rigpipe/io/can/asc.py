"""Vector ASC logs, vectorised and streaming: :class:`AscFrames`.

The text is read in bounded, line-aligned chunks (:data:`CHUNK_BYTES`; ``.asc.gz``
inflated on the fly, bounded like every gzip input). One numba kernel (:func:`_scan`)
walks a chunk's bytes once and parses the lines that make up nearly every log into
columns:

* classic CAN ``t ch id[x] Rx|Tx d dlc b0 b1 ...`` (``base hex`` or ``dec``),
* remote frames ``t ch id Rx|Tx r [dlc]``,
* error frames ``t ch ErrorFrame ...`` and ``t CANFD ch Rx|Tx ErrorFrame ...``,
* CAN FD ``t CANFD ch Rx|Tx id [name] brs esi dlc len b0 ... bn ...``.

Every other non-blank line (the header, comments, ``Begin/End TriggerBlock``, ``Start of
measurement``, chip status, statistics, J1939 transport, events, anything damaged) gets a
slot and goes to the slow path (:meth:`AscFrames._slow`), which classifies it with
python-can's own regular expression and, for a frame line the kernel declined, calls
python-can's own line parser — the same code, so rare lines cannot differ. Lines that
are neither frames nor a known kind are counted per kind with their first line number
(``report["asc"]``), never dropped silently. A frame line python-can cannot parse is an
:class:`InputError` naming the line (with ``salvage``: skipped, counted and warned).

Times are parsed from the decimal text as integers, exact int64 ns (python-can's float
seconds are exact to well under 1 ns for the usual ≤ 10⁵ s). ``timestamps relative``
files hold the delta to the previous frame: summed as int64, exact. The start is the
``date`` line to the ms (taken as UTC, as rigpipe always has). Buses are 1-based as
written. Batches are :class:`FrameArrays` of at most ``batch_frames`` frames, so memory
is bounded by the chunk and the batch, not the file.
"""
from __future__ import annotations

import io
import logging
import re
from datetime import datetime, timezone
from pathlib import Path
from typing import Callable, Iterator

import numpy as np
from numba import njit

from rigpipe.errors import InputError
from rigpipe.io.can.blf import BATCH_FRAMES, BlfFrames, read_all
from rigpipe.io.can.frames import FD_DLC_TO_LEN, MAX_DATA, FrameArrays
from rigpipe.io.can.blf import MAX_CHANNEL
from rigpipe.io.can.inflate import _Budget, _BoundedGzip, _GzipBroken

#: bytes of text read per chunk (cut at the last newline)
CHUNK_BYTES = 1 << 22
#: longest line (longer: counted as ``too_long``, not parsed)
MAX_LINE = 1 << 16
MAX_ID = 0x1FFFFFFF

_FD_LEN = FD_DLC_TO_LEN.astype(np.int64)
#: slot kinds the kernel writes
K_FRAME, K_SLOW = 1, 2

_MSG = re.compile(r"\d+\.\d+\s+(\d+\s+(\w+\s+(Tx|Rx)|ErrorFrame)|CANFD)", re.ASCII | re.IGNORECASE)
_KINDS = [  # (report key, pattern on the stripped line), first match wins
    ("header_date", re.compile(r"date\s+\w+\s+.+", re.I)),
    ("header_base", re.compile(r"base\s+(hex|dec)", re.I)),
    ("header_events", re.compile(r"(no)?\s*internal\s+events\s+logged", re.I)),
    ("comment", re.compile(r"//")),
    ("trigger_block", re.compile(r"(begin|end)\s+triggerblock", re.I)),
    ("start_of_measurement", re.compile(r"\d+\.\d+\s+start of measurement", re.I)),
    ("chip_status", re.compile(r"\d+\.\d+\s+can\s+\d+\s+status", re.I)),
    ("statistic", re.compile(r"\d+\.\d+\s+\d+\s+statistic", re.I)),
    ("j1939_transport", re.compile(r"\d+\.\d+\s+\d+\s+j1939tp", re.I)),
    ("event", re.compile(r"\d+\.\d+\s+\S+", re.I)),      # other time-stamped events (SV:, log trigger, ...)
]


# ---------------------------------------------------------------- the kernel
@njit(cache=True, nogil=True)
def _lower(c):
    return c + 32 if 65 <= c <= 90 else c


@njit(cache=True, nogil=True)
def _skip_ws(buf, i, end):
    while i < end and (buf[i] == 32 or buf[i] == 9 or buf[i] == 13):
        i += 1
    return i


@njit(cache=True, nogil=True)
def _tok_end(buf, i, end):
    while i < end and not (buf[i] == 32 or buf[i] == 9 or buf[i] == 13):
        i += 1
    return i


@njit(cache=True, nogil=True)
def _int(buf, a, b, base):
    """Value of buf[a:b] in ``base`` (10 or 16); -1 if empty, not digits or > 2**40."""
    if a >= b:
        return -1
    v = 0
    for i in range(a, b):
        c = buf[i]
        if 48 <= c <= 57:
            d = c - 48
        elif base == 16 and 97 <= _lower(c) <= 102:
            d = _lower(c) - 87
        else:
            return -1
        v = v * base + d
        if v > (1 << 40):
            return -1
    return v


@njit(cache=True, nogil=True)
def _word_is(buf, a, b, w0, w1):
    """buf[a:b] equals the two lower-case letters w0 w1 (case-insensitive)."""
    return b - a == 2 and _lower(buf[a]) == w0 and _lower(buf[a + 1]) == w1


@njit(cache=True, nogil=True)
def _is_errorframe(buf, a, end):
    word = (101, 114, 114, 111, 114, 102, 114, 97, 109, 101)  # "errorframe"
    if end - a < 10:
        return False
    for j in range(10):
        if _lower(buf[a + j]) != word[j]:
            return False
    return True


@njit(cache=True, nogil=True)
def _decimal(buf, a, b, digits, need_dot):
    """Decimal buf[a:b] in units of 10**-digits (half up beyond), exact int; -1 if not [0-9]+(.[0-9]+)."""
    i = a
    whole = 0
    scale = 1
    for _ in range(digits):
        scale *= 10
    limit = 9_000_000_000_000_000_000 // scale
    while i < b and 48 <= buf[i] <= 57:
        whole = whole * 10 + (buf[i] - 48)
        i += 1
        if whole > limit:
            return -1
    if i == a or (need_dot and (i >= b or buf[i] != 46)):
        return -1
    frac = 0
    nd = 0
    if i < b and buf[i] == 46:
        i += 1
        if i == b:
            return -1
        while i < b and 48 <= buf[i] <= 57:
            if nd < digits:
                frac = frac * 10 + (buf[i] - 48)
            elif nd == digits and buf[i] >= 53:
                frac += 1
            nd += 1
            i += 1
    if i != b:
        return -1
    for _ in range(nd, digits):
        frac *= 10
    return whole * scale + frac


@njit(cache=True, nogil=True)
def _line(buf, s, end, base, fd_len, k, t_ns, ids, ext, fd, rtr, err, dlc, length, data, chan, mism):
    """Parse one stripped line buf[s:end] into row k; True if it is a frame the kernel took."""
    # -- time: digits '.' digits (python-can's ASC_MESSAGE_REGEX), exact to the ns
    i = _tok_end(buf, s, end)
    if i >= end:
        return False
    t = _decimal(buf, s, i, 9, True)
    if t < 0:
        return False
    # -- channel or CANFD
    a = _skip_ws(buf, i, end)
    b = _tok_end(buf, a, end)
    is_fd = False
    if b - a == 5 and _lower(buf[a]) == 99 and _lower(buf[a + 1]) == 97 and _lower(buf[a + 2]) == 110 \
            and _lower(buf[a + 3]) == 102 and _lower(buf[a + 4]) == 100:
        is_fd = True
        a = _skip_ws(buf, b, end)
        b = _tok_end(buf, a, end)
    ch = _int(buf, a, b, 10)
    if ch < 0:
        return False
    a = _skip_ws(buf, b, end)
    if is_fd:                               # direction first, then maybe ErrorFrame
        b = _tok_end(buf, a, end)
        if b == a:
            return False
        a = _skip_ws(buf, b, end)
    if _is_errorframe(buf, a, end):
        t_ns[k] = t
        ids[k] = 0
        ext[k] = True                     # as python-can's Message default (is_extended_id=True)
        fd[k] = is_fd
        rtr[k] = False
        err[k] = True
        dlc[k] = 0
        length[k] = 0
        chan[k] = ch
        data[k, :] = 0
        return True
    # -- identifier
    b = _tok_end(buf, a, end)
    x = b > a and _lower(buf[b - 1]) == 120
    ident = _int(buf, a, b - 1 if x else b, base)
    if ident < 0 or ident > 0xFFFFFFFF:
        return False
    a = _skip_ws(buf, b, end)
    nbytes = 0
    remote = False
    code = 0
    if not is_fd:
        b = _tok_end(buf, a, end)
        if not (_word_is(buf, a, b, 116, 120) or _word_is(buf, a, b, 114, 120)):   # Tx | Rx
            return False
        a = _skip_ws(buf, b, end)
        b = _tok_end(buf, a, end)
        if b == a:
            return False
        if _lower(buf[a]) == 114:         # 'r': remote, optional decimal-digit dlc
            remote = True
            a = _skip_ws(buf, b, end)
            b = _tok_end(buf, a, end)
            if b > a:
                dig = True
                for j in range(a, b):
                    if not (48 <= buf[j] <= 57):
                        dig = False
                if dig:
                    code = _int(buf, a, b, base)
                    if code < 0:
                        return False
            dl = code
        else:
            a = _skip_ws(buf, b, end)
            b = _tok_end(buf, a, end)
            code = _int(buf, a, b, base)
            if code < 0:
                return False
            dl = code if code <= 15 else 15
            nbytes = fd_len[dl] if fd_len[dl] < 8 else 8
            dl = fd_len[dl]
            a = _skip_ws(buf, b, end)
    else:
        b = _tok_end(buf, a, end)             # name or brs
        if b == a:
            return False
        dig = True
        for j in range(a, b):
            if not (48 <= buf[j] <= 57):
                dig = False
        a = _skip_ws(buf, b, end)
        if not dig:                           # a frame name: brs follows
            b = _tok_end(buf, a, end)
            if b == a:
                return False
            a = _skip_ws(buf, b, end)
        b = _tok_end(buf, a, end)             # esi
        if b == a:
            return False
        a = _skip_ws(buf, b, end)
        b = _tok_end(buf, a, end)             # dlc code (base)
        code = _int(buf, a, b, base)
        if code < 0:
            return False
        a = _skip_ws(buf, b, end)
        b = _tok_end(buf, a, end)             # data length (decimal)
        nl = _int(buf, a, b, 10)
        if nl < 0 or nl > 64:
            return False
        a = _skip_ws(buf, b, end)
        if a >= end:                          # python-can needs a rest after the length
            return False
        if nl == 0:
            remote = True
            dl = code
        else:
            cc = code if code <= 15 else 15
            if fd_len[cc] != nl:
                mism[0] += 1
            dl = nl
            nbytes = nl
    # -- data bytes (fewer than announced when the line ends: a short frame, kept)
    got = 0
    data[k, :] = 0
    while got < nbytes:
        a = _skip_ws(buf, a, end)
        if a >= end:
            break
        b = _tok_end(buf, a, end)
        v = _int(buf, a, b, base)
        if v < 0 or v > 255:
            return False                      # python-can raises: the slow path reports it
        data[k, got] = v
        got += 1
        a = b
    t_ns[k] = t
    ids[k] = ident
    ext[k] = x
    fd[k] = is_fd
    rtr[k] = remote
    err[k] = False
    dlc[k] = dl if dl <= 255 else 255
    length[k] = got
    chan[k] = ch
    return True


@njit(cache=True, nogil=True)
def _next_line(buf, pos, n):
    """(first non-blank byte, end of the stripped line, the newline) of the line at ``pos``."""
    e = pos
    while e < n and buf[e] != 10:
        e += 1
    s = _skip_ws(buf, pos, e)
    stop = e
    while stop > s and (buf[stop - 1] == 32 or buf[stop - 1] == 9 or buf[stop - 1] == 13):
        stop -= 1
    return s, stop, e


@njit(cache=True, nogil=True)
def _scan(buf, pos, n, base, fd_len, cap, kind, line_no, line_at, line_end, t_ns, ids, ext, fd, rtr, err,
          dlc, length, data, chan, mism, lineno0):
    """Parse lines of buf[pos:n] (every line ends with a newline) into at most ``cap`` slots.

    Returns (slots, position after the last line taken, lines taken)."""
    k = 0
    lines = 0
    while pos < n and k < cap:
        s, stop, e = _next_line(buf, pos, n)
        lines += 1
        if stop > s:
            line_no[k] = lineno0 + lines
            line_at[k] = s
            line_end[k] = stop
            if stop - s <= 65536 and _line(buf, s, stop, base, fd_len, k, t_ns, ids, ext, fd, rtr, err, dlc,
                                            length, data, chan, mism):
                kind[k] = 1
            else:
                kind[k] = 2
            k += 1
        pos = e + 1
    return k, pos, lines


# ---------------------------------------------------------------- the reader
class _Quiet(logging.Handler):
    """Counts python-can's warnings while it parses a rare line (e.g. a DLC/length mismatch)."""

    def __init__(self):
        super().__init__(level=logging.WARNING)
        self.count = 0

    def emit(self, record):
        self.count += 1


class AscFrames(BlfFrames):
    """Iterate a Vector ASC (or ``.asc.gz``) as :class:`FrameArrays` batches (file order).

    Same interface as :class:`~rigpipe.io.can.blf.BlfFrames` (``salvage``, ``batch_frames``,
    ``progress``; :attr:`report` and :attr:`start_ns` after the iteration), so
    :func:`~rigpipe.io.can.readers.read_frames` and the CAN ingest use either unchanged.
    ``report["asc"]`` counts the lines per kind (``lines``) with the first line number of
    each kind (``first_line``), ``unknown_lines`` (kinds ``unknown``/``too_long``/
    ``bad_frame``), and ``base`` / ``timestamps``.
    """

    def __init__(self, path: str | Path, *, salvage: bool = False, batch_frames: int = BATCH_FRAMES,
                 progress: Callable[[int, int], None] | None = None, chunk_bytes: int = CHUNK_BYTES):
        super().__init__(path, salvage=salvage, batch_frames=batch_frames, progress=progress)
        self.report = {"format": "asc", "warnings": []}
        self.chunk_bytes = max(int(chunk_bytes), 1 << 10)

    # -- iteration
    def __iter__(self) -> Iterator[FrameArrays]:
        path = self.path
        disk = path.stat().st_size
        gz = path.name.lower().endswith(".gz")
        self._init_counts()
        self.base, self.relative, self.date = 16, False, None
        self.header_done = False
        self.kinds: dict[str, int] = {}
        self.first: dict[str, int] = {}
        self.bad_examples: list[str] = []
        self.mismatch = np.zeros(1, np.int64)
        self._big_ids: dict[int, int] = {}
        self._tsum = 0
        try:
            with open(path, "rb") as raw:
                f = io.BufferedReader(_BoundedGzip(raw, _Budget(path, disk)), 1 << 16) if gz else raw
                self._raw, self._disk = raw, disk
                yield from self._chunks(f)
        except _GzipBroken as exc:
            raise InputError(f"{path}: {' '.join(str(exc).split()) or 'damaged gzip stream'}") from None
        self._finish_text()

    def _chunks(self, f) -> Iterator[FrameArrays]:
        path = self.path
        tail = b""
        lineno = 0
        cap = max(1, self.batch_frames)
        cols = _alloc(cap)
        while True:
            block = f.read(self.chunk_bytes)
            eof = not block
            text = tail + block
            if not text:
                break
            cut = len(text) if eof else text.rfind(b"\n") + 1
            if cut == 0:
                if len(text) > MAX_LINE:
                    raise InputError(f"{path}:{lineno + 1}: line longer than {MAX_LINE:,} bytes "
                                     f"(not a {self.report['format'].upper()} log?)")
                tail = text
                continue
            body, tail = text[:cut], text[cut:]
            if eof and not body.endswith(b"\n"):
                body += b"\n"
            if not lineno:
                self._prepare(body)
            buf = np.frombuffer(body, np.uint8)
            pos, n = 0, len(body)
            while pos < n:
                k, pos, lines = self._kernel(buf, pos, n, cap, cols, lineno)
                lineno += lines
                if k:
                    fr = self._slots(body, k, cols)
                    if fr is not None and len(fr):
                        yield fr
            if eof:
                break

    def _prepare(self, body: bytes) -> None:
        """The header (``date``, ``base``, comments) before the first frame line, so the kernel knows the base."""
        for raw in body[:MAX_LINE].split(b"\n")[:50]:
            line = raw.decode("utf-8", "replace").strip()
            if m := re.match(r"base\s+(?P<b>hex|dec)(?:\s+timestamps\s+(?P<t>absolute|relative))?", line, re.I):
                self.base = 10 if m.group("b").lower() == "dec" else 16
                self.relative = (m.group("t") or "absolute").lower() == "relative"
            elif not (not line or line.startswith("//") or re.match(r"date\s|(no)?\s*internal\s+events", line, re.I)):
                break

    def _kernel(self, buf, pos, n, cap, cols, lineno):
        return _scan(buf, pos, n, self.base, _FD_LEN, cap, *cols, self.mismatch, lineno)

    def _slots(self, body: bytes, k: int, cols) -> FrameArrays | None:
        kind, line_no, line_at, line_end, t_ns, ids, ext, fd, rtr, err, dlc, length, data, chan = cols
        kind = kind[:k]
        slow = np.flatnonzero(kind == K_SLOW)
        keep = kind == K_FRAME
        for j in slow.tolist():
            line = body[int(line_at[j]):int(line_end[j])].decode("utf-8", "replace")
            keep[j] = self._slow(line, int(line_no[j]), j, cols)
        if not self.header_done and keep.any():
            self.header_done = True
        idx = np.flatnonzero(keep)
        if not idx.size:
            return None
        t = t_ns[idx].copy()
        if self.relative:              # each frame line holds the delta to the previous frame
            t = np.cumsum(t) + self._tsum
            self._tsum = int(t[-1])
        i64 = ids[idx]
        c = {"id": i64.astype(np.uint32), "ext": ext[idx].copy(), "fd": fd[idx].copy(), "rtr": rtr[idx].copy(),
             "err": err[idx].copy(), "dlc": dlc[idx].astype(np.int64), "length": length[idx].astype(np.int64),
             "data": data[idx].copy(), "channel": chan[idx].copy(),
             "rel": t.astype(np.uint64), "time_ok": t < 9_200_000_000_000_000_000, "_id": i64, "_line": line_no[idx]}
        for key, col, limit, what in (("identifier_over_29_bits", "_id", MAX_ID, "identifier 0x{:X} does not fit 29 bits"),
                                      ("bus_number_out_of_range", "channel", MAX_CHANNEL,
                                       "bus (channel) {} is out of range 0.." + str(MAX_CHANNEL))):
            over = c[col] > limit
            if not over.any():         # the value as written (a huge one is held beside the slots)
                continue
            i = int(np.flatnonzero(over)[0])
            ln = int(c["_line"][i])
            v = self._big_ids.get((col, ln), int(c[col][i]))
            msg = f"{self.path}:{ln}: frame {self.n + i + 1}: " + what.format(v)
            if not self.salvage:
                raise InputError(f"{msg} (pass salvage=True / --salvage to drop such frames)")
            self.dropped[key] = self.dropped.get(key, 0) + int(over.sum())
            self.dropped.setdefault(key + "_example", msg)
            c = {k2: v2[~over] for k2, v2 in c.items()}
            self.n += int(over.sum())
        del c["_id"], c["_line"]
        self._big_ids.clear()
        fr = self._batch_cols(c)
        if fr is not None:
            fr.meta = {"path": str(self.path), "format": self.report["format"]}
        return fr

    # -- the slow path: header, comments, events, rare frame lines
    def _count(self, kind: str, lineno: int, line: str | None = None) -> None:
        self.kinds[kind] = self.kinds.get(kind, 0) + 1
        self.first.setdefault(kind, lineno)
        if line is not None and len(self.bad_examples) < 5:
            self.bad_examples.append(f"line {lineno}: {line[:120]}")

    def _slow(self, line: str, lineno: int, j: int, cols) -> bool:
        """Classify a line the kernel did not take; parse it with python-can if it is a frame."""
        if self._too_long(line, lineno):
            return False
        if not self.header_done:
            if m := re.match(r"date\s+\w+\s+(?P<d>.+)", line, re.I):
                self.date = m.group("d")
                self.start_ns = _date_ns(self.date)
                self._count("header_date", lineno)
                return False
            if m := re.match(r"base\s+(?P<b>hex|dec)(?:\s+timestamps\s+(?P<t>absolute|relative))?", line, re.I):
                self.base = 10 if m.group("b").lower() == "dec" else 16
                self.relative = (m.group("t") or "absolute").lower() == "relative"
                self._count("header_base", lineno)
                return False
        if _MSG.match(line):
            msg = self._python_can(line, lineno)
            if msg is None:
                return False
            self._hold_id(msg, lineno)
            _fill(cols, j, msg, _decimal_ns(line.split(None, 1)[0], 9), 1)
            return True
        for name, rx in _KINDS:
            if rx.match(line):
                self._count(name, lineno)
                return False
        self._count("unknown", lineno, line)
        return False

    def _python_can(self, line: str, lineno: int):
        """python-can's own parser for one frame line; a failure is reported (or salvaged)."""
        import can.io.asc

        r = getattr(self, "_pc", None)
        if r is None:
            r = self._pc = can.io.asc.ASCReader(io.StringIO(""), base="hex")
        r._converted_base = self.base
        quiet = _Quiet()
        lg = logging.getLogger("can")
        lg.addHandler(quiet)
        try:
            ts, ch, rest = line.split(None, 2)
            kw: dict = {"timestamp": 0.0}
            if ch.upper() == "CANFD":
                kw["is_fd"] = True
                return r._process_fd_can_frame(rest, kw)
            kw["channel"] = int(ch) - 1
            return r._process_classic_can_frame(rest, kw)
        except Exception as exc:      # python-can's ValueError/IndexError on a damaged line
            return self._bad_line(exc, lineno, line)
        finally:
            lg.removeHandler(quiet)
            self.mismatch[0] += quiet.count

    def _hold_id(self, msg, lineno: int) -> None:
        """An identifier beyond int64 (python-can reads any length): kept for the message, clipped in the slot."""
        if msg.arbitration_id > MAX_ID:
            self._big_ids[("_id", lineno)] = int(msg.arbitration_id)
            msg.arbitration_id = min(int(msg.arbitration_id), 1 << 62)
        if msg.channel is not None and not 0 <= int(msg.channel) < MAX_CHANNEL:
            self._big_ids[("channel", lineno)] = int(msg.channel) + (1 if self.report["format"] == "asc" else 0)
            msg.channel = 1 << 40                  # beyond int16: flagged bus_number_out_of_range

    def _too_long(self, line: str, lineno: int) -> bool:
        """A line beyond MAX_LINE: InputError naming it, or with salvage counted (``too_long``)."""
        if len(line) <= MAX_LINE:
            return False
        if not self.salvage:
            raise InputError(f"{self.path}:{lineno}: line longer than {MAX_LINE:,} bytes "
                             f"(pass salvage=True / --salvage to skip such lines)")
        self._count("too_long", lineno, line)
        return True

    def _bad_line(self, exc: Exception, lineno: int, line: str) -> None:
        """A frame line python-can cannot parse: InputError naming the line, or with salvage counted."""
        what = (f"{self.path}:{lineno}: cannot parse the {self.report['format'].upper()} frame line "
                f"({' '.join(str(exc).split())[:120] or type(exc).__name__}): {line[:100]}")
        if not self.salvage:
            raise InputError(what + " (pass salvage=True / --salvage to skip such lines)") from None
        self._count("bad_frame", lineno, line)
        return None

    # -- the end
    def _finish_text(self) -> None:
        name, rep, w = self.path.name, self.report, self.report["warnings"]
        unknown = {k: self.kinds[k] for k in ("unknown", "too_long", "bad_frame") if self.kinds.get(k)}
        rep["asc"] = {"lines": dict(sorted(self.kinds.items())), "first_line": dict(sorted(self.first.items())),
                      "unknown_lines": int(sum(unknown.values())), "base": "dec" if self.base == 10 else "hex",
                      "timestamps": "relative" if self.relative else "absolute",
                      "fd_dlc_length_mismatch": int(self.mismatch[0])}
        if unknown:
            rep["asc"]["unknown_examples"] = self.bad_examples
            rep["unparsed_lines"], rep["unparsed_examples"] = int(sum(unknown.values())), self.bad_examples
            w.append(f"{name}: {sum(unknown.values())} line(s) not understood and not read ("
                     + ", ".join(f"{k} ×{c} from line {self.first[k]}" for k, c in unknown.items())
                     + f"; e.g. {self.bad_examples[0]})")
        if self.mismatch[0]:
            w.append(f"{name}: {int(self.mismatch[0])} CAN FD line(s) whose DLC code does not match their data "
                     f"length (the data length is taken)")
        self._report_counts()


def _decimal_ns(tok: str, digits: int) -> int:
    """A decimal time token (s: ``digits`` 9, ms: 6) as int ns, exact (python-can's regex made it digits)."""
    a, _, b = tok.partition(".")
    return int(a) * 10 ** digits + int((b + "0" * digits)[:digits])


_T_LIMIT = 9_200_000_000_000_000_000


def _fill(cols, j: int, msg, t: int, channel_base: int) -> None:
    """Slot ``j`` from a python-can message (a rare line parsed by python-can itself)."""
    t_ns, ids, ext, fd, rtr, err, dlc, length, data, chan = cols[4:]
    t_ns[j] = min(t, _T_LIMIT)                   # beyond: flagged time_out_of_range by the batch checks
    ids[j] = msg.arbitration_id
    ext[j], fd[j], rtr[j], err[j] = msg.is_extended_id, msg.is_fd, msg.is_remote_frame, msg.is_error_frame
    dlc[j] = min(int(msg.dlc), 255)
    n = min(len(msg.data), MAX_DATA)
    data[j, :] = 0
    data[j, :n] = np.frombuffer(bytes(msg.data[:n]), np.uint8)
    length[j] = n
    ch = 0 if msg.channel is None else int(msg.channel) + channel_base
    chan[j] = ch if 0 <= ch < (1 << 40) else (1 << 40)      # beyond int16: flagged bus_number_out_of_range


def _alloc(cap: int):
    return (np.zeros(cap, np.int8), np.zeros(cap, np.int64), np.zeros(cap, np.int64), np.zeros(cap, np.int64),
            np.zeros(cap, np.int64), np.zeros(cap, np.int64), np.zeros(cap, bool), np.zeros(cap, bool),
            np.zeros(cap, bool), np.zeros(cap, bool), np.zeros(cap, np.int64), np.zeros(cap, np.int64),
            np.zeros((cap, MAX_DATA), np.uint8), np.zeros(cap, np.int64))


def _date_ns(date: str) -> int | None:
    """The ``date`` line's wall time to the ms, taken as UTC (python-can's locale-independent parser)."""
    import can.io.asc

    try:
        local = can.io.asc.ASCReader._datetime_to_timestamp(date)
        wall = datetime.fromtimestamp(local).replace(tzinfo=timezone.utc)
        return int(round(wall.timestamp() * 1000)) * 1_000_000
    except (ValueError, TypeError, AttributeError, OverflowError, OSError):
        return None


def read_asc(path: str | Path, *, salvage: bool = False, progress=None) -> tuple[FrameArrays, dict]:
    """All frames of an ASC log as one :class:`FrameArrays` and the report (see :class:`AscFrames`)."""
    return read_all(AscFrames(path, salvage=salvage, progress=progress), "asc")
