"""PEAK TRC logs (versions 1.0, 1.1, 1.3, 2.0, 2.1), vectorised and streaming: :class:`TrcFrames`.

The same machinery as :mod:`rigpipe.io.can.asc` (bounded line-aligned chunks, one numba pass
over the bytes, rare lines through python-can's own parser, unknown lines counted per kind
with their first line number). The header (``;$FILEVERSION``, ``;$STARTTIME``, ``;$COLUMNS``)
is read by python-can's ``TRCReader._extract_header``; the kernel (:func:`_trc_line`) then
takes the data lines of the version's layout:

=======  ==========================================  ===============================
version  columns                                     frames the kernel takes
=======  ==========================================  ===============================
1.0      ``N) O I dlc D..``                          all but ``FFFFFFFF`` (bus info)
1.1      ``N) O Tx|Rx I dlc D..``                    ``Tx``/``Rx``
1.3      ``N) O B Tx|Rx I - dlc D..``                ``Tx``/``Rx``
2.0/2.1  ``$COLUMNS`` (``N,O,T,[B,]I,d,[R,]L|l,D``)  ``DT FD FB FE BI`` (``RR`` etc.: python-can)
=======  ==========================================  ===============================

Times: the offset column (ms, decimal) as exact int64 ns plus ``$STARTTIME`` to the µs (as
rigpipe did before). Buses as python-can numbers them (1 when the version has no bus column).
``dlc`` is the payload length in bytes: a CAN FD type's ``L`` column holds the DLC *code*
(ISO 11898-1 Table 5), mapped to 0..64 here (python-can keeps the code); an ``l`` column holds
the length itself (python-can turns it into the code). Data bytes are those present on the
line: a 2.x frame with fewer bytes than its DLC is kept and counted as short.
"""
from __future__ import annotations

import io
import re
from pathlib import Path

import numpy as np
from numba import njit

from rigpipe.errors import InputError
from rigpipe.io.can.asc import (AscFrames, _FD_LEN, _decimal, _decimal_ns, _fill, _int, _next_line, _Quiet, _skip_ws,
                                _tok_end)
from rigpipe.io.can.blf import read_all
from rigpipe.io.can.frames import MAX_DATA, FrameArrays

MAX_TOKENS = 80

#: layout vector: version, O, T, B, I, L, L-is-length, D (token indices; -1 = absent)
V, O, T, B, I, L, LLEN, D = range(8)


@njit(cache=True, nogil=True)
def _trc_line(buf, s, end, lay, k, ta, tb, t_ns, ids, ext, fd, rtr, err, dlc, length, data, chan):
    """One stripped data line buf[s:end] of the layout ``lay`` into row k; True if the kernel took it."""
    nt = 0
    a = s
    while a < end and nt < MAX_TOKENS:
        b = _tok_end(buf, a, end)
        ta[nt] = a
        tb[nt] = b
        nt += 1
        a = _skip_ws(buf, b, end)
    if a < end:
        return False
    ver = lay[V]
    d0 = lay[D]
    if nt <= lay[L] or nt <= lay[I] or nt <= lay[O]:
        return False
    t = _decimal(buf, ta[lay[O]], tb[lay[O]], 6, False)       # ms → ns
    if t < 0:
        return False
    ia, ib = ta[lay[I]], tb[lay[I]]
    ident = _int(buf, ia, ib, 16)
    if ident < 0 or ident > 0xFFFFFFFF:
        return False
    is_fd = False
    remote = False
    if ver < 20:
        if ver == 10 and ident == 0xFFFFFFFF:
            return False                      # bus information line: python-can drops it (counted)
        if lay[T] >= 0:
            ty0, ty1 = ta[lay[T]], tb[lay[T]]
            if not (ty1 - ty0 == 2 and (buf[ty0] == 84 or buf[ty0] == 82) and buf[ty0 + 1] == 120):   # Tx Rx
                return False                  # Warng, Error, ...: python-can decides
        code = _int(buf, ta[lay[L]], tb[lay[L]], 10)
        if code < 0 or code > 64:
            return False
        if nt > d0 and tb[d0] - ta[d0] == 3 and buf[ta[d0]] == 82 and buf[ta[d0] + 1] == 84 and buf[ta[d0] + 2] == 82:
            remote = True                     # RTR
            nb = 0
        else:
            if nt - d0 != code:               # python-can: IndexError (fewer) or not its layout (more)
                return False
            nb = code
        dl = code
    else:
        ty0, ty1 = ta[lay[T]], tb[lay[T]]
        if ty1 - ty0 != 2:
            return False
        c0, c1 = buf[ty0], buf[ty0 + 1]
        if c0 == 68 and c1 == 84:             # DT
            is_fd = False
        elif (c0 == 70 and (c1 == 68 or c1 == 66 or c1 == 69)) or (c0 == 66 and c1 == 73):   # FD FB FE BI
            is_fd = True
        else:
            return False                      # RR, ST, ER, EC ...: python-can decides
        code = _int(buf, ta[lay[L]], tb[lay[L]], 10)
        if code < 0:
            return False
        if lay[LLEN] == 1:
            dl = code                         # the length itself
            if dl > 64:
                return False
        elif is_fd:
            dl = _FD_LEN_K[code if code <= 15 else 15]
        else:
            dl = code
        nb = nt - d0 if nt > d0 else 0
        if code == 0:
            nb = 0
        elif nb == 0:
            return False                      # python-can: no data column (IndexError)
        if nb > MAX_DATA:
            return False
    data[k, :] = 0
    for j in range(nb):
        x0, x1 = ta[d0 + j], tb[d0 + j]
        if ver >= 20 and x1 - x0 != 2:        # bytearray.fromhex: pairs of hex digits
            return False
        v = _int(buf, x0, x1, 16)
        if v < 0 or v > 255:
            return False
        data[k, j] = v
    t_ns[k] = t
    ids[k] = ident
    ext[k] = ib - ia > 4
    fd[k] = is_fd
    rtr[k] = remote
    err[k] = False
    dlc[k] = dl
    length[k] = nb
    chan[k] = _int(buf, ta[lay[B]], tb[lay[B]], 10) if lay[B] >= 0 else 1
    return chan[k] >= 0


_FD_LEN_K = _FD_LEN


@njit(cache=True, nogil=True)
def _scan_trc(buf, pos, n, lay, cap, kind, line_no, line_at, line_end, t_ns, ids, ext, fd, rtr, err,
              dlc, length, data, chan, lineno0):
    """Lines of buf[pos:n] into at most ``cap`` slots (comments ``;`` and blank lines skipped)."""
    ta = np.empty(MAX_TOKENS, np.int64)
    tb = np.empty(MAX_TOKENS, np.int64)
    k = 0
    lines = 0
    while pos < n and k < cap:
        s, stop, e = _next_line(buf, pos, n)
        lines += 1
        if stop > s and buf[s] != 59:
            line_no[k] = lineno0 + lines
            line_at[k] = s
            line_end[k] = stop
            ok = lay[V] > 0 and stop - s <= 65536 and _trc_line(buf, s, stop, lay, k, ta, tb, t_ns, ids, ext, fd,
                                                                 rtr, err, dlc, length, data, chan)
            kind[k] = 1 if ok else 2
            k += 1
        pos = e + 1
    return k, pos, lines


class TrcFrames(AscFrames):
    """Iterate a PEAK TRC (or ``.trc.gz``) as :class:`FrameArrays` batches; interface of
    :class:`~rigpipe.io.can.blf.BlfFrames`. ``report["trc"]`` holds ``version``, ``columns``,
    the line counts per kind (``lines``, ``first_line``) and ``unknown_lines``."""

    FORMAT = "trc"

    def __init__(self, path, **kw):
        super().__init__(path, **kw)
        self.report = {"format": "trc", "warnings": []}
        self.layout = np.full(8, -1, np.int64)
        self.layout[V] = 0
        self._pcr = None

    def _prepare(self, body: bytes) -> None:
        import can.io.trc

        head = []
        for raw in body[:1 << 20].split(b"\n"):
            line = raw.decode("utf-8", "replace").strip()
            if line.startswith(";"):
                head.append(line)
            elif line:
                break
        r = can.io.trc.TRCReader(io.StringIO("\n".join(head + ["0"]) + "\n"))
        try:
            r._extract_header()
        except (ValueError, NotImplementedError) as exc:
            raise InputError(f"{self.path}: TRC header: {' '.join(str(exc).split())}") from None
        st = r._start_time
        self.start_ns = int(round(st * 1e6)) * 1000 if st else None
        r._start_time = 0.0
        self._pcr = r
        ver = {can.io.trc.TRCFileVersion.V1_1: 11, can.io.trc.TRCFileVersion.V1_3: 13,
               can.io.trc.TRCFileVersion.V2_0: 20, can.io.trc.TRCFileVersion.V2_1: 20}.get(r.file_version, 10)
        lay = self.layout
        lay[V] = ver
        self.version = {10: "1.0", 11: "1.1", 13: "1.3"}.get(ver) or r.file_version.name[1:].replace("_", ".")
        if ver == 10:
            lay[O], lay[I], lay[L], lay[D] = 1, 2, 3, 4
        elif ver == 11:
            lay[O], lay[T], lay[I], lay[L], lay[D] = 1, 2, 3, 4, 5
        elif ver == 13:
            lay[O], lay[B], lay[T], lay[I], lay[L], lay[D] = 1, 2, 3, 4, 6, 7
        else:
            c = r.columns
            if not all(x in c for x in "OTID") or not ("L" in c or "l" in c) or c["D"] != max(c.values()):
                lay[V] = 0                     # an unusual column order: every line through python-can
            else:
                lay[O], lay[T], lay[I], lay[D] = c["O"], c["T"], c["I"], c["D"]
                lay[B] = c.get("B", -1)
                lay[L], lay[LLEN] = (c["l"], 1) if "l" in c else (c["L"], 0)

    def _kernel(self, buf, pos, n, cap, cols, lineno):
        return _scan_trc(buf, pos, n, self.layout, cap, *cols, lineno)

    def _slow(self, line: str, lineno: int, j: int, cols) -> bool:
        """A data line the kernel declined: python-can's own ``_parse_line`` decides."""
        if self._too_long(line, lineno):
            return False
        import logging

        quiet = _Quiet()
        lg = logging.getLogger("can")
        lg.addHandler(quiet)
        try:
            msg = self._pcr._parse_line(line)
        except Exception as exc:       # python-can's ValueError on a damaged line
            self._bad_line(exc, lineno, line)
            return False
        finally:
            lg.removeHandler(quiet)
        if msg is None:
            cols_ = line.split()
            if quiet.count:
                self._count("bad_frame", lineno, line)       # python-can: "Failed to parse message"
            elif self.layout[V] == 10 and len(cols_) > 2 and cols_[2] == "FFFFFFFF":
                self._count("bus_info", lineno)
            else:
                ty = cols_[self.layout[T]] if 0 <= self.layout[T] < len(cols_) else "?"
                self._count(f"type_{ty}" if re.fullmatch(r"\w{1,8}", ty) else "unknown", lineno,
                            None if re.fullmatch(r"\w{1,8}", ty) else line)
            return False
        self._hold_id(msg, lineno)
        tok = line.split()[int(self.layout[O]) if self.layout[O] >= 0 else 1]
        _fill(cols, j, msg, _decimal_ns(tok, 6), 0)
        return True

    def _finish_text(self) -> None:
        super()._finish_text()
        rep = self.report
        info = rep.pop("asc")
        for k in ("base", "timestamps", "fd_dlc_length_mismatch"):
            info.pop(k, None)
        info["version"] = getattr(self, "version", None)
        info["columns"] = None if self._pcr is None else "".join(self._pcr.columns) or None
        rep["trc"] = info


def read_trc(path: str | Path, *, salvage: bool = False, progress=None) -> tuple[FrameArrays, dict]:
    """All frames of a TRC log as one :class:`FrameArrays` and the report (see :class:`TrcFrames`)."""
    return read_all(TrcFrames(path, salvage=salvage, progress=progress), "trc")
