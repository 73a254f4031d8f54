"""Vectorised, streaming reader of Vector BLF logs (no python-can on the hot path).

A BLF file is a 144-byte ``LOGG`` header and a sequence of objects (``LOBJ``
base header: signature, header size, header version, object size, type). The
frames sit inside ``LOG_CONTAINER`` objects (type 10), stored or zlib
compressed, usually 128 KiB uncompressed each, and an object may straddle two
containers. This module reads them in three steps, none of them a Python step
per frame:

1. **Containers** (:class:`_Containers`): the top-level objects are walked one
   at a time (a container is ~2700 frames), every size is checked against the
   bytes present, each zlib container is inflated with a bound (its declared
   size, :data:`~rigpipe.io.can.inflate.MAX_BLF_CONTAINER`, and the file's
   :func:`~rigpipe.io.can.inflate.inflate_limit`). Payloads are joined into
   buffers of about :data:`BUFFER_BYTES`, with the incomplete object at the end
   of one buffer carried over to the next.
2. **Object offsets** (:func:`_walk`, numba): the offset of object *k + 1* is
   the offset of object *k* plus its size, then up to 3 bytes of padding
   before the next ``LOBJ`` — a recurrence over variable lengths (classic
   frames are 48 bytes, CAN FD objects 100–140, markers and text any size),
   which numpy cannot express without a Python loop; this small compiled
   kernel is the only per-object loop. It stops at an incomplete object (the
   carried remainder), a lost signature or an object smaller than its header
   (damage, with its position), or after ``batch_frames`` objects (bounded
   batches).
3. **Fields** (:func:`_decode`): for each object type the fixed part of all its
   objects is copied into one contiguous ``(m, width)`` byte array
   (:func:`_gather`, numba, a memcpy per object) and viewed as a numpy
   structured array (:data:`CAN_MSG`, :data:`CAN_FD_MSG`, :data:`CAN_FD_MSG_64`,
   :data:`CAN_ERROR_EXT` — the layouts of python-can's ``can/io/blf.py``); the
   columns of :class:`~rigpipe.io.can.frames.FrameArrays` are numpy
   expressions over them.

Object types read as frames: ``CAN_MESSAGE`` (1), ``CAN_MESSAGE2`` (86),
``CAN_ERROR_EXT`` (73), ``CAN_FD_MESSAGE`` (100), ``CAN_FD_MESSAGE_64`` (101);
object header versions 1 and 2; time stamps in 10 µs (flag 1) or 1 ns units,
added as integers to the header's start time (ms): exact int64 ns. Every other
type is counted per type (``report["blf"]["object_types"]``) and named in a
warning, as are objects with an unknown header version and objects too small
for the fields of their type.

Differences from python-can's ``BLFReader`` (all tested in
``tests/test_can_vectorised.py``):

* a ``CAN_FD_MESSAGE_64`` whose data field is shorter than its valid-byte count
  keeps the bytes present (``length < dlc``, counted as short); python-can pads
  it with zeros (its issue 1905), so the signals beyond the bytes present read 0;
* a truncated or damaged file is reported with the byte position (python-can
  stops silently, or loops on an object of size 0); with ``salvage`` every
  complete object before the break is kept;
* an object smaller than the fields of its type is counted, not read
  (python-can reads the next object's bytes as its fields);
* the data of a ``CAN_FD_MESSAGE_64`` never reaches beyond its own object.
"""
from __future__ import annotations

import io
import zlib
from datetime import datetime, timezone
from pathlib import Path
from typing import Callable, Iterator

import numpy as np
from numba import njit

from rigpipe.errors import InputError
from rigpipe.io.can.frames import FD_DLC_TO_LEN, MAX_DATA, FrameArrays
from rigpipe.io.can.inflate import MAX_BLF_CONTAINER, _Budget, _BoundedGzip, _GzipBroken

FILE_HEADER_MIN = 72          # python-can's FILE_HEADER_STRUCT.size
OBJ_BASE = 16
CONTAINER_HEAD = 16           # compression method (u2), 6 pad, uncompressed size (u4), 4 pad
LOG_CONTAINER = 10
CAN_MESSAGE, CAN_ERROR_EXT, CAN_MESSAGE2, CAN_FD_MESSAGE, CAN_FD_MESSAGE_64 = 1, 73, 86, 100, 101
CAN_OBJECTS = {CAN_MESSAGE, CAN_ERROR_EXT, CAN_MESSAGE2, CAN_FD_MESSAGE, CAN_FD_MESSAGE_64}
OBJECT_NAMES = {1: "CAN_MESSAGE", 2: "CAN_ERROR", 3: "CAN_OVERLOAD", 4: "CAN_STATISTIC", 5: "APP_TRIGGER",
                6: "ENV_INTEGER", 10: "LOG_CONTAINER", 11: "LIN_MESSAGE", 65: "APP_TEXT", 72: "REALTIMECLOCK",
                73: "CAN_ERROR_EXT", 86: "CAN_MESSAGE2", 96: "GLOBAL_MARKER", 100: "CAN_FD_MESSAGE",
                101: "CAN_FD_MESSAGE_64", 115: "TEST_STRUCTURE", 126: "ETHERNET_FRAME_EX"}
#: decompressed bytes joined before objects are walked (≈ 87 k classic frames)
BUFFER_BYTES = 4 << 20
#: most objects decoded into one batch of frames (bounds a batch at ≈ 11 MB of FrameArrays)
BATCH_FRAMES = 1 << 17
_PAD = 128                    # zero bytes after a buffer: fixed-width gathers never leave it
MAX_CHANNEL = 32767
TEN_MICS = 1                  # object header flag: time stamp in 10 µs units (else 1 ns)

# fixed parts after the object header (python-can's CAN_MSG_STRUCT & co.)
OBJ_HEAD = np.dtype([("flags", "<u4"), ("client_or_status", "<u4"), ("ts", "<u8")])      # bytes 16..32
CAN_MSG = np.dtype([("channel", "<u2"), ("flags", "u1"), ("dlc", "u1"), ("id", "<u4"), ("data", "u1", (8,))])
CAN_FD_MSG = np.dtype([("channel", "<u2"), ("flags", "u1"), ("dlc", "u1"), ("id", "<u4"), ("frame_length", "<u4"),
                       ("bit_count", "u1"), ("fd_flags", "u1"), ("valid", "u1"), ("_pad", "V5"),
                       ("data", "u1", (64,))])
CAN_FD_MSG_64 = np.dtype([("channel", "u1"), ("dlc", "u1"), ("valid", "u1"), ("tx_count", "u1"), ("id", "<u4"),
                          ("frame_length", "<u4"), ("flags", "<u4"), ("btr_arb", "<u4"), ("btr_data", "<u4"),
                          ("brs_offset", "<u4"), ("crc_offset", "<u4"), ("bit_count", "<u2"), ("dir", "u1"),
                          ("ext_data_offset", "u1"), ("crc", "<u4"), ("data", "u1", (64,))])
CAN_ERROR_EXT_MSG = np.dtype([("channel", "<u2"), ("length", "<u2"), ("flags", "<u4"), ("ecc", "u1"),
                              ("position", "u1"), ("dlc", "u1"), ("_pad", "u1"), ("frame_length", "<u4"),
                              ("id", "<u4"), ("flags_ext", "<u2"), ("_pad2", "V2"), ("data", "u1", (8,))])
FD64_FIXED = 40               # CAN_FD_MSG_64 without its data
#: bytes of fields each frame type needs after its object header
_NEED = {CAN_MESSAGE: CAN_MSG.itemsize, CAN_MESSAGE2: CAN_MSG.itemsize, CAN_ERROR_EXT: CAN_ERROR_EXT_MSG.itemsize,
         CAN_FD_MESSAGE: CAN_FD_MSG.itemsize, CAN_FD_MESSAGE_64: FD64_FIXED}
_EXT = np.uint32(0x80000000)
_FRAME_TYPE = np.zeros(256, bool)
_FRAME_TYPE[list(CAN_OBJECTS)] = True
_ID = np.uint32(0x1FFFFFFF)


# ---------------------------------------------------------------- kernels
@njit(cache=True, nogil=True)
def _u32(buf, p):
    return np.int64(buf[p]) | (np.int64(buf[p + 1]) << 8) | (np.int64(buf[p + 2]) << 16) | (np.int64(buf[p + 3]) << 24)


@njit(cache=True, nogil=True)
def _walk(buf, n, pos, offs, sizes, types, hvers):
    """Objects of ``buf[:n]`` from ``pos`` (python-can's inner loop, without the fields).

    Each object starts at the first ``LOBJ`` within 4 bytes of the end of the previous one.
    Returns ``(objects found, position, status, value)``: status 0 = ``offs`` full (call
    again from ``position``), 1 = the rest from ``position`` is an incomplete object (carry
    it), 2 = no ``LOBJ`` where an object must start, 3 = an object declares ``value`` bytes,
    less than its 16-byte base header.
    """
    k = 0
    cap = offs.shape[0]
    while k < cap:
        p = -1
        q = pos
        while q <= pos + 4 and q + 4 <= n:
            if buf[q] == 76 and buf[q + 1] == 79 and buf[q + 2] == 66 and buf[q + 3] == 74:
                p = q
                break
            q += 1
        if p < 0:
            if pos + 8 > n:
                return k, pos, 1, 0
            return k, pos, 2, 0
        if p + 16 > n:
            return k, pos, 1, 0
        size = _u32(buf, p + 8)
        if size < 16:
            return k, p, 3, size
        if p + size > n:
            return k, pos, 1, 0
        offs[k] = p
        sizes[k] = size
        types[k] = _u32(buf, p + 12)
        hvers[k] = np.int64(buf[p + 6]) | (np.int64(buf[p + 7]) << 8)
        k += 1
        pos = p + size
    return k, pos, 0, 0


@njit(cache=True, nogil=True)
def _gather(buf, starts, width, out):
    """``out[i] = buf[starts[i]:starts[i] + width]`` (``buf`` is padded: never out of range)."""
    for i in range(starts.shape[0]):
        s = starts[i]
        for j in range(width):
            out[i, j] = buf[s + j]


def _rows(buf: np.ndarray, starts: np.ndarray, dtype: np.dtype) -> np.ndarray:
    """The records of ``dtype`` at byte offsets ``starts`` of ``buf`` as a structured array.

    Objects at a constant stride (a run of one frame type, the usual case) are viewed in
    place (no copy); otherwise each record is copied into one contiguous array first.
    """
    m = starts.size
    if m > 1:
        step = int(starts[1] - starts[0])
        if step >= dtype.itemsize and starts[-1] - starts[0] == step * (m - 1) \
                and (m < 3 or bool(np.all(np.diff(starts) == step))):
            return np.ndarray((m,), dtype, buffer=buf, offset=int(starts[0]), strides=(step,))
    out = np.empty((m, dtype.itemsize), np.uint8)
    _gather(buf, starts.astype(np.int64), dtype.itemsize, out)
    return out.view(dtype)[:, 0]


# ---------------------------------------------------------------- header
def start_ns_of(header: bytes) -> int | None:
    """The file's start time (``SYSTEMTIME`` at byte 40, to the ms, taken as UTC) as int ns, or None.

    As python-can: a date that is not a calendar date, or one before 1990, is no start time.
    """
    st = np.frombuffer(header, "<u2", 8, 40).tolist()
    try:
        t = datetime(st[0], st[1], st[3], st[4], st[5], st[6], st[7] * 1000, tzinfo=timezone.utc)
    except (ValueError, OverflowError):
        return None
    d = t - datetime(1970, 1, 1, tzinfo=timezone.utc)
    ms = (d.days * 86400 + d.seconds) * 1000 + d.microseconds // 1000
    return ms * 1_000_000 if ms > 631152000_000 else None


# ---------------------------------------------------------------- top-level objects
class _Containers:
    """The payloads of a BLF's containers, one top-level object at a time, sizes checked.

    ``out`` is the integrity report (``truncated``, ``at_byte``, ``reason``, ``corrupt``,
    ``objects``, ``file_size``, ``header_file_size``, ``object_types`` of top-level
    objects other than containers, ``unknown_compression``). A break stops the walk:
    ``corrupt`` = the file goes on past a damaged object; else the file ends inside one,
    and what could be inflated of the cut container is still handed on (as python-can does).
    """

    def __init__(self, path: Path, f, size: int | None, budget: _Budget):
        self.path, self.f, self.size, self.budget = path, f, size, budget
        self.out: dict = {"truncated": False, "at_byte": None, "reason": "", "objects": 0, "file_size": size,
                          "unknown_compression": 0}
        self.types: dict[int, int] = {}
        self.where = "the file" if size is not None else "the decompressed stream"
        self.header = self._header()

    def cut(self, at: int, reason: str, corrupt: bool = False) -> None:
        self.out.update(truncated=True, at_byte=at, reason=reason, corrupt=corrupt)

    def _header(self) -> bytes:
        path, f = self.path, self.f
        try:
            head = f.read(FILE_HEADER_MIN)
        except _GzipBroken as exc:
            raise InputError(f"{path}: not a readable gzip file ({exc})") from None
        if len(head) < FILE_HEADER_MIN or head[:4] != b"LOGG":
            raise InputError(f"{path}: not a BLF file (no LOGG header)")
        hs = int.from_bytes(head[4:8], "little")
        self.out["header_file_size"] = int.from_bytes(head[16:24], "little")
        if hs < FILE_HEADER_MIN:
            raise InputError(f"{path}: BLF header size field (byte 4) says {hs} bytes, less than the "
                             f"{FILE_HEADER_MIN}-byte file header")
        try:
            got = _skip(f, hs - FILE_HEADER_MIN)
        except _GzipBroken:
            got = -1
        if got != hs - FILE_HEADER_MIN:
            size = self.size
            raise InputError(f"{path}: BLF header size field (byte 4) says {hs} bytes, past the end of "
                             f"{self.where} ({size if size is not None else 'shorter'}"
                             f"{' bytes' if size is not None else ''}); no object can be found")
        self.pos = hs
        return head

    def __iter__(self) -> Iterator[tuple[int, bytes]]:
        """``(byte of the container, payload)`` for every stored or zlib container."""
        try:
            yield from self._objects()
        except _GzipBroken as exc:
            self.cut(self.pos, f"the gzip stream ends early or is corrupt ({exc}) after {self.pos} "
                               f"decompressed bytes")
        out = self.out
        if self.size is None:
            out["file_size"] = self.pos if not out["truncated"] else None
        end = out["file_size"] if out["file_size"] is not None else self.pos
        if not out["truncated"] and out["header_file_size"] and out["header_file_size"] > end:
            self.cut(end, f"header says {out['header_file_size']} bytes, file has {end}")

    def _objects(self) -> Iterator[tuple[int, bytes]]:
        f, size, where, path = self.f, self.size, self.where, self.path
        while True:
            pos = self.pos
            h = f.read(OBJ_BASE)
            if len(h) < OBJ_BASE:
                _BoundedGzip.check(f)
            if not h:
                return
            if len(h) < OBJ_BASE:
                if h.strip(b"\x00"):
                    self.cut(pos, f"{len(h)} stray bytes after the last object")
                return
            obj_size = int.from_bytes(h[8:12], "little")
            obj_type = int.from_bytes(h[12:16], "little")
            if h[:4] != b"LOBJ":
                return self.cut(pos, "object signature LOBJ missing", True)
            if obj_size < OBJ_BASE:
                return self.cut(pos, f"object at byte {pos} declares {obj_size} bytes, less than its "
                                     f"{OBJ_BASE}-byte header", True)
            beyond = size is not None and pos + obj_size > size
            if obj_type != LOG_CONTAINER:
                self.types[obj_type] = self.types.get(obj_type, 0) + 1
                if beyond:
                    return self.cut(pos, f"object of {obj_size} bytes at byte {pos} but {where} ends at byte {size}")
                if size is not None:
                    f.seek(obj_size - OBJ_BASE, 1)
                elif _skip(f, obj_size - OBJ_BASE) < obj_size - OBJ_BASE:
                    return self.cut(pos, f"object of {obj_size} bytes at byte {pos} but {where} ends early")
            else:
                if obj_size - OBJ_BASE > MAX_BLF_CONTAINER + (1 << 20):
                    if beyond:
                        return self.cut(pos, f"object of {obj_size} bytes at byte {pos} but {where} ends at "
                                             f"byte {size}")
                    raise InputError(f"{path}: BLF container at byte {pos} holds {obj_size:,} bytes, more than "
                                     f"the {MAX_BLF_CONTAINER >> 20} MiB a container may; refused")
                want = obj_size - OBJ_BASE if not beyond else max(0, size - pos - OBJ_BASE)
                body = f.read(want)
                if len(body) < want:
                    _BoundedGzip.check(f)
                cut_short = beyond or len(body) < obj_size - OBJ_BASE
                if len(body) < CONTAINER_HEAD:
                    if cut_short:
                        return self.cut(pos, self._ends(pos, obj_size, len(body)))
                    return self.cut(pos, f"container object at byte {pos} declares {obj_size} bytes, less than "
                                         f"its {OBJ_BASE + CONTAINER_HEAD}-byte header", True)
                method = int.from_bytes(body[0:2], "little")
                usize = int.from_bytes(body[8:12], "little")
                payload = memoryview(body)[CONTAINER_HEAD:]
                if method == 2:
                    dec, why = self._inflate(pos, payload, usize, cut_short)
                    if dec:
                        yield pos, dec
                    if cut_short:
                        return self.cut(pos, self._ends(pos, obj_size, len(body)))
                    if dec is None:          # corrupt: cut already
                        return
                    if why is not None:
                        return self.cut(pos, why)
                elif method == 0:
                    yield pos, bytes(payload)
                else:
                    self.out["unknown_compression"] += 1     # python-can warns and skips it too
                if cut_short:
                    return self.cut(pos, self._ends(pos, obj_size, len(body)))
            self.out["objects"] += 1
            pad = obj_size % 4
            if pad:
                _skip(f, pad)
            self.pos = pos + obj_size + pad

    def _ends(self, pos: int, obj_size: int, got: int) -> str:
        end = self.size if self.size is not None else pos + OBJ_BASE + got
        return f"object of {obj_size} bytes at byte {pos} but {self.where} ends at byte {end}"

    def _inflate(self, pos: int, payload, usize: int, cut_short: bool) -> tuple[bytes | None, str | None]:
        """Inflate one zlib container; (payload or None when corrupt, reason of an incomplete one)."""
        path = self.path
        if usize > MAX_BLF_CONTAINER:
            raise InputError(f"{path}: zlib container at byte {pos} declares {usize:,} uncompressed bytes, more "
                             f"than the {MAX_BLF_CONTAINER >> 20} MiB a container may; refused before "
                             f"decompressing")
        bound = (usize or MAX_BLF_CONTAINER) + 1
        z = zlib.decompressobj()
        try:
            dec = z.decompress(payload, bound)
        except zlib.error as exc:
            if cut_short:
                return None, None
            self.cut(pos, f"corrupt zlib container at byte {pos}: {exc}", True)
            return None, None
        self.budget.take(len(dec), f"the zlib container at byte {pos}")
        if len(dec) >= bound:
            raise InputError(f"{path}: zlib container at byte {pos} inflates beyond its declared "
                             f"{usize or MAX_BLF_CONTAINER:,} bytes; refused (decompression bomb)")
        if cut_short:
            return dec, None
        if not z.eof or (usize and len(dec) != usize):
            return dec, f"zlib container at byte {pos} incomplete ({len(dec)} of {usize} bytes)"
        return dec, None


def _skip(f, n: int) -> int:
    """Read and drop ``n`` bytes of ``f`` in bounded chunks; bytes actually skipped."""
    done = 0
    while done < n:
        got = len(f.read(min(n - done, 1 << 20)))
        if not got:
            break
        done += got
    return done


# ---------------------------------------------------------------- frames of one buffer
def _decode(buf: np.ndarray, offs: np.ndarray, sizes: np.ndarray, types: np.ndarray, hvers: np.ndarray,
            counts: dict) -> dict | None:
    """Frame columns of the objects at ``offs`` (file order), or None when none is a frame.

    Returns a dict of columns: ``rel`` (uint64 time ticks → ns, with ``time_ok``), ``id``,
    ``ext``, ``fd``, ``rtr``, ``err``, ``dlc`` (int64, announced bytes), ``length``,
    ``data`` ((n, 64) uint8, zero beyond ``length``), ``channel`` (int64, as stored: 1-based).
    """
    is_frame = _FRAME_TYPE[np.minimum(types, 255)]
    good_hv = (hvers == 1) | (hvers == 2)
    bad_hv = ~good_hv
    if bad_hv.any():
        counts["unknown_header_version"] = counts.get("unknown_header_version", 0) + int(bad_hv.sum())
    body = np.where(hvers == 2, 40, 32).astype(np.int64)
    need = np.zeros(types.size, np.int64)
    for t, w in _NEED.items():
        need[types == t] = w
    small = is_frame & good_hv & (body + need > sizes)
    if small.any():
        mt = counts.setdefault("too_small", {})
        for t, c in zip(*np.unique(types[small], return_counts=True)):
            mt[int(t)] = mt.get(int(t), 0) + int(c)
    keep = is_frame & good_hv & ~small
    if not keep.any():
        return None
    if not keep.all():
        offs, sizes, types, body = offs[keep], sizes[keep], types[keep], body[keep]
    o, sz, ty, bo = offs, sizes, types, offs + body
    n = int(o.size)
    head = _rows(buf, o + 16, OBJ_HEAD)
    ticks = head["ts"]
    ten = head["flags"] == TEN_MICS
    if ten.any():
        time_ok = np.where(ten, ticks <= np.uint64((2 ** 63 - 1) // 10_000), ticks <= np.uint64(2 ** 63 - 1))
        rel = np.where(ten, ticks * np.uint64(10_000), ticks)
    else:
        time_ok, rel = ticks <= np.uint64(2 ** 63 - 1), ticks
    cols = {
        "rel": rel, "time_ok": time_ok, "id": np.empty(n, np.uint32), "ext": np.empty(n, bool),
        "fd": np.zeros(n, bool), "rtr": np.empty(n, bool), "err": np.zeros(n, bool),
        "dlc": np.empty(n, np.int64), "length": np.empty(n, np.int64),
        "data": np.zeros((n, MAX_DATA), np.uint8), "channel": np.empty(n, np.int64),
    }
    groups = [(CAN_MSG, (CAN_MESSAGE, CAN_MESSAGE2)), (CAN_ERROR_EXT_MSG, (CAN_ERROR_EXT,)),
              (CAN_FD_MSG, (CAN_FD_MESSAGE,)), (CAN_FD_MSG_64, (CAN_FD_MESSAGE_64,))]
    for dt, tys in groups:
        sel = (ty == tys[0]) if len(tys) == 1 else np.isin(ty, tys)
        if not sel.any():
            continue
        idx = slice(None) if sel.all() else np.flatnonzero(sel)
        r = _rows(buf, bo[idx], dt)
        raw_id = r["id"]
        cols["id"][idx] = raw_id & _ID
        cols["ext"][idx] = (raw_id & _EXT) != 0
        cols["channel"][idx] = r["channel"]
        if dt is CAN_FD_MSG or dt is CAN_FD_MSG_64:
            code = r["dlc"].astype(np.int64)
            cols["dlc"][idx] = np.where(code <= 15, FD_DLC_TO_LEN[np.minimum(code, 15)], 64)
        else:
            cols["dlc"][idx] = r["dlc"]
        if dt is CAN_FD_MSG:
            cols["fd"][idx] = (r["fd_flags"] & 0x1) != 0
            rtr = (r["flags"] & 0x80) != 0
            ln = np.minimum(r["valid"].astype(np.int64), 64)
        elif dt is CAN_FD_MSG_64:
            flags = r["flags"]
            cols["fd"][idx] = (flags & 0x1000) != 0
            rtr = (flags & 0x10) != 0
            oo = o[idx]
            hsize = buf[oo + 4].astype(np.int64) | (buf[oo + 5].astype(np.int64) << 8)
            ext_off = r["ext_data_offset"].astype(np.int64)
            osize = sz[idx]
            # python-can (issue 1905): the data field ends at ext_data_offset (or the object end); it is
            # shorter than ``valid`` when the writer stored fewer bytes -- kept short here, never padded
            field_len = np.where(ext_off > 0, ext_off, osize) - hsize - FD64_FIXED
            inside = osize - (bo[idx] - oo) - FD64_FIXED            # never beyond the object
            ln = np.clip(np.minimum(np.minimum(r["valid"].astype(np.int64), field_len), inside), 0, 64)
        else:
            rtr = (r["flags"] & 0x80) != 0 if dt is CAN_MSG else np.zeros(r.size, bool)
            ln = np.minimum(r["dlc"].astype(np.int64), 8)
            if dt is CAN_ERROR_EXT_MSG:
                cols["err"][idx] = True
        if rtr.any():
            ln = np.where(rtr, 0, ln)             # python-can: a remote frame has no data
        cols["rtr"][idx] = rtr
        cols["length"][idx] = ln
        data = r["data"]
        w = data.shape[1]
        if int(ln.min()) < w:                     # zero the bytes beyond the data present
            data = np.where(np.arange(w)[None, :] < ln[:, None], data, 0)
        cols["data"][idx, :w] = data
    return cols


# ---------------------------------------------------------------- the reader
class BlfFrames:
    """Iterate a BLF (or ``.blf.gz``) as :class:`FrameArrays` batches of at most ``batch_frames`` frames.

    Parameters
    ----------
    path : the log.
    salvage : at a break (truncated or damaged file), or a frame whose bus or time cannot be
        held, keep what is complete and warn (with the byte position) instead of raising.
    batch_frames : most objects per batch (memory: ≈ 85 bytes per frame of a batch).
    progress : ``progress(bytes_read, file_size)`` every 65,536 frames and at the end.
    decode : False = only walk and count the objects (:func:`blf_integrity`).

    After the iteration, :attr:`report` holds what ``read_frames`` reports (``blf``,
    ``frames``, ``short_frames``, ``warnings`` ...). Batches are in file order.
    """

    def __init__(self, path: str | Path, *, salvage: bool = False, batch_frames: int = BATCH_FRAMES,
                 progress: Callable[[int, int], None] | None = None, decode: bool = True):
        self.path = Path(path)
        self.salvage, self.batch_frames, self.progress, self.decode = salvage, int(batch_frames), progress, decode
        self.report: dict = {"format": "blf", "warnings": []}
        self.start_ns: int | None = None

    # -- iteration
    def __iter__(self) -> Iterator[FrameArrays]:
        path = self.path
        disk = path.stat().st_size
        budget = _Budget(path, disk)
        gz = path.name.lower().endswith(".gz")
        with open(path, "rb") as raw:
            f = io.BufferedReader(_BoundedGzip(raw, budget), 1 << 16) if gz else raw
            cont = _Containers(path, f, None if gz else disk, budget)
            self.start_ns = start_ns_of(cont.header)
            self._init_counts()
            self._raw, self._disk = raw, disk
            yield from self._frames(cont)
        self._finish(cont)

    def _init_counts(self) -> None:
        self.n = 0                      # frames handed out
        self.counts: dict = {}
        self.inner_types: dict[int, int] = {}
        self.short, self.short_ex, self.over8, self.err, self.rtr = 0, [], 0, 0, 0
        self.dropped: dict = {}
        self.damage: tuple | None = None
        self.tail_bytes = b""
        self._reported = 0
        self.tmin = self.tmax = None

    def _frames(self, cont: _Containers) -> Iterator[FrameArrays]:
        tail = b""
        parts: list[bytes] = []
        starts: list[tuple[int, int]] = []          # (offset in the buffer, container byte)
        have = 0
        for at, payload in cont:
            starts.append((len(tail) + have, at))
            parts.append(payload)
            have += len(payload)
            if have >= BUFFER_BYTES:
                tail = yield from self._buffer(tail, parts, starts)
                if self.damage is not None:
                    return
                parts, starts, have = [], [], 0
        if parts or tail:
            tail = yield from self._buffer(tail, parts, starts)
        self.tail_bytes = tail if self.damage is None else b""

    def _buffer(self, tail: bytes, parts: list, starts: list) -> Iterator[FrameArrays]:
        """Walk and decode one buffer (``tail`` + ``parts``); return the incomplete rest."""
        n = len(tail) + sum(len(x) for x in parts)
        buf = np.empty(n + _PAD, np.uint8)
        buf[n:] = 0
        at = 0
        for x in (tail, *parts):
            buf[at:at + len(x)] = np.frombuffer(x, np.uint8)
            at += len(x)
        cap = max(1, self.batch_frames)
        offs = np.empty(cap, np.int64)
        sizes = np.empty(cap, np.int64)
        types = np.empty(cap, np.int64)
        hvers = np.empty(cap, np.int64)
        pos = 0
        while True:
            k, pos, status, value = _walk(buf, n, pos, offs, sizes, types, hvers)
            if k:
                ty = types[:k]
                for t, c in zip(*np.unique(ty, return_counts=True)):
                    self.inner_types[int(t)] = self.inner_types.get(int(t), 0) + int(c)
                if self.decode:
                    fr = self._batch(buf, offs[:k].copy(), sizes[:k].copy(), ty.copy(), hvers[:k].copy())
                    if fr is not None and len(fr):
                        yield fr
            if status == 0:
                continue
            if status == 1:
                return bytes(buf[pos:n])
            cpos = next((c for off, c in reversed(starts) if off <= pos), starts[0][1] if starts else 0)
            if status == 2:
                why = (f"no object signature LOBJ at byte {pos} of the objects inside the container at byte {cpos}")
            else:
                why = (f"an object inside the container at byte {cpos} declares {value} bytes, less than its "
                       f"16-byte header")
            self.damage = (cpos, why)
            return b""

    def _batch(self, buf, offs, sizes, types, hvers) -> FrameArrays | None:
        cols = _decode(buf, offs, sizes, types, hvers, self.counts)
        if cols is None:
            return None
        return self._batch_cols(cols)

    def _batch_cols(self, cols: dict) -> FrameArrays:
        """Decoded columns (``id ext fd rtr err dlc length data channel rel time_ok``) → a checked batch
        (shared with the text readers, :mod:`rigpipe.io.can.asc`)."""
        path, salvage = self.path, self.salvage
        n0 = self.n
        checks = {"bus_number_out_of_range": cols["channel"] > MAX_CHANNEL,
                  "time_out_of_range": ~cols["time_ok"] | (cols["rel"] >= np.uint64(9_200_000_000_000_000_000))}
        bad = np.zeros(cols["id"].size, bool)
        for k, m in checks.items():
            if not m.any():
                continue
            i = int(np.flatnonzero(m)[0])
            if k == "bus_number_out_of_range":
                what = f"bus (channel) {int(cols['channel'][i])} is out of range 0..{MAX_CHANNEL}"
            else:
                what = f"time stamp of {int(cols['rel'][i])} ns after the start is beyond ±9.2e9 s"
            c = int(m.sum())
            if not salvage:
                raise InputError(f"{path}: frame {n0 + i + 1}: {what}" + (f" ({c} such frames)" if c > 1 else "")
                                 + " (pass salvage=True / --salvage to drop such frames)")
            self.dropped[k] = self.dropped.get(k, 0) + c
            self.dropped.setdefault(k + "_example", f"{path}: frame {n0 + i + 1}: {what}")
            bad |= m
        if bad.any():
            cols = {k: v[~bad] for k, v in cols.items()}
        n = int(cols["id"].size)
        self.n += int(bad.size)            # frame numbers count the dropped ones too (as python-can yields them)
        rel = cols["rel"].astype(np.int64)
        start = self.start_ns or 0
        if n:
            lo, hi = int(rel.min()), int(rel.max())
            if start and not (start + hi < (1 << 63)):
                raise InputError(f"{path}: the file's start time ({start / 1e9:.6g} s since 1970) plus the "
                                 f"frame times is beyond int64 ns (years 1678..2262)")
            self.tmin = lo if self.tmin is None else min(self.tmin, lo)
            self.tmax = hi if self.tmax is None else max(self.tmax, hi)
        dlc, fd, rtr, err, ln = cols["dlc"], cols["fd"], cols["rtr"], cols["err"], cols["length"]
        over8 = ~fd & (dlc > 8)            # classic CAN: DLC codes 9..15 mean 8 bytes (ISO 11898-1)
        dlc = np.where(over8, 8, np.minimum(dlc, MAX_DATA))
        short = (ln < dlc) & ~rtr & ~err
        if short.any():
            idx = np.flatnonzero(short)
            self.short_ex += [f"frame {n0 + int(i) + 1} id 0x{int(cols['id'][i]):X}: {int(ln[i])} data bytes, "
                              f"DLC {int(dlc[i])}" for i in idx[: max(0, 5 - len(self.short_ex))]]
        self.short += int(short.sum())
        self.over8 += int(over8.sum())
        self.err += int(err.sum())
        self.rtr += int(rtr.sum())
        fr = FrameArrays(time_ns=rel + np.int64(start) if n else rel, arbitration_id=cols["id"], is_extended=cols["ext"], is_fd=fd,
                         is_remote=rtr, is_error=err, dlc=dlc.astype(np.uint8), length=ln.astype(np.uint8),
                         data=cols["data"], channel=cols["channel"].astype(np.int16),
                         absolute=self.start_ns is not None, meta={"path": str(path), "format": "blf"})
        if self.progress is not None and self.n // 65536 > self._reported:
            self._reported = self.n // 65536
            try:
                where = int(self._raw.tell())
            except (OSError, ValueError):
                where = 0
            self.progress(min(where, self._disk), self._disk)
        return fr

    # -- the end: integrity, counts and warnings
    def _finish(self, cont: _Containers) -> None:
        path, name, rep = self.path, self.path.name, self.report
        out = cont.out
        if self.damage is not None:         # inside a container read before any later break: first in the file
            cont.cut(self.damage[0], self.damage[1], True)
        if self.tail_bytes and self.tail_bytes.strip(b"\x00"):
            out["partial_object_bytes"] = len(self.tail_bytes)
            if not out["truncated"]:
                cont.cut(cont.pos, "last object incomplete")
        types = dict(cont.types)
        for t, c in self.inner_types.items():
            types[t] = types.get(t, 0) + c
        out["object_types"] = dict(sorted(types.items()))
        other = {t: c for t, c in types.items() if t not in CAN_OBJECTS}
        out["non_can_objects"] = int(sum(other.values()))
        if not out.get("unknown_compression"):
            out.pop("unknown_compression", None)
        for k in ("unknown_header_version", "too_small"):
            if self.counts.get(k):
                out[k] = self.counts[k]
        rep["blf"] = out
        if not self.decode:
            return
        if out["truncated"] and not self.salvage:
            raise InputError(f"{path}: truncated BLF at byte {out['at_byte']}: {out['reason']} "
                             f"(pass salvage=True / --salvage to keep the frames before the break)")
        w = rep["warnings"]
        if out["non_can_objects"]:
            w.append(f"{name}: {out['non_can_objects']} non-CAN BLF object(s) not read "
                     "(" + ", ".join(f"{OBJECT_NAMES.get(t) or f'type {t}'} ×{c}" for t, c in other.items()) + ")")
        if out.get("unknown_header_version"):
            w.append(f"{name}: {out['unknown_header_version']} BLF object(s) with an unknown object header "
                     f"version (not 1 or 2) not read")
        if out.get("too_small"):
            w.append(f"{name}: BLF object(s) too small for the fields of their type not read ("
                     + ", ".join(f"{OBJECT_NAMES.get(t, t)} ×{c}" for t, c in out["too_small"].items()) + ")")
        if out.get("unknown_compression"):
            w.append(f"{name}: {out['unknown_compression']} BLF container(s) with an unknown compression method "
                     f"not read")
        if out["truncated"]:
            w.append(f"{name}: truncated BLF at byte {out['at_byte']} ({out['reason']}); frames before the "
                     f"break kept")
        self._report_counts(lambda n_kept: not n_kept and out["truncated"],
                            f"{path}: no frame could be read before the break ({out.get('reason')})")

    def _report_counts(self, empty_is_error=None, empty_why: str = "") -> None:
        """The frame counts, dropped and short frames into :attr:`report` (shared with the text readers)."""
        name, rep, w = self.path.name, self.report, self.report["warnings"]
        if self.dropped:
            rep["dropped"] = self.dropped
            n_drop = sum(v for k, v in self.dropped.items() if not k.endswith("_example"))
            ex = next(v for k, v in self.dropped.items() if k.endswith("_example"))
            w.append(f"{name}: {n_drop} frame(s) dropped whose identifier, bus or time cannot be held "
                     f"(salvage; e.g. {ex})")
        n_kept = self.n - sum(v for k, v in self.dropped.items() if not k.endswith("_example"))
        if empty_is_error is not None and empty_is_error(n_kept):
            raise InputError(empty_why)
        rep.update({"frames": n_kept, "short_frames": self.short, "short_examples": self.short_ex,
                    "classic_dlc_over_8": self.over8, "error_frames": self.err, "remote_frames": self.rtr,
                    "time_exact": True, "absolute_time": self.start_ns is not None})
        if self.short:
            w.append(f"{name}: {self.short} frame(s) carry fewer data bytes than their DLC "
                     f"(e.g. {self.short_ex[0]}); signals beyond the bytes present are missing")
        if self.progress is not None:
            self.progress(self._disk, self._disk)


def read_blf(path: str | Path, *, salvage: bool = False, progress=None) -> tuple[FrameArrays, dict]:
    """All frames of a BLF as one :class:`FrameArrays` and the report (see :class:`BlfFrames`)."""
    return read_all(BlfFrames(path, salvage=salvage, progress=progress), "blf")


def read_all(it, fmt: str) -> tuple[FrameArrays, dict]:
    """Every batch of a streaming frame reader (:class:`BlfFrames`, ``AscFrames`` …) as one FrameArrays."""
    parts = list(it)
    frames = FrameArrays.concatenate(parts) if parts else FrameArrays.empty()
    frames.absolute = it.start_ns is not None
    frames.meta = {"path": str(it.path), "format": fmt}
    return frames, it.report


def blf_integrity(path: str | Path) -> dict:
    """Walk a BLF's object structure; report where (if anywhere) it is truncated.

    python-can's ``BLFReader`` stops silently at a short read. Here every
    top-level object header (``LOBJ``, size) is checked against the bytes
    present, each zlib container is decompressed (bounded: at most its declared
    size, at most :data:`MAX_BLF_CONTAINER`, and the file's inflate limit,
    a ``.gz`` stream included) and compared with its declared uncompressed
    size, the objects inside are walked, and the header's file size is compared
    with the real one. The file is streamed.

    Returns
    -------
    dict with ``truncated`` (bool), ``at_byte`` (offset of the first incomplete
    object or None), ``reason``, ``corrupt``, ``objects`` (complete top-level
    objects), ``object_types`` (count per type, inside containers too),
    ``non_can_objects`` and ``header_file_size`` / ``file_size``.

    Raises
    ------
    InputError for what no salvage can read around: not a BLF, a header whose
    size field points past the end, a container beyond the decompression bounds.
    """
    it = BlfFrames(path, salvage=True, decode=False)
    for _ in it:
        pass
    return it.report["blf"]
