"""Seeds, mutations and invariants of the CAN parsers, shared by the hypothesis properties
(tests/test_can_fuzz.py) and the atheris harness (fuzz/fuzz_can.py).

Invariant of every input (a CAN log of any text format, BLF bytes, or a DBC): success or
:class:`rigpipe.errors.InputError` with one line, never another exception; within
:data:`TIME_LIMIT_S`; counts that add up (report vs frames, decode groups vs data frames,
salvage never loses what the strict read kept). Memory is checked by the callers.
"""
from __future__ import annotations

import struct
import tempfile
import time
from pathlib import Path

import numpy as np

from rigpipe.errors import InputError

ROOT = Path(__file__).resolve().parents[1]
DBC = ROOT / "schemas" / "can" / "rig_encoders.dbc"
#: per-input time limit, s (a loaded 2-core machine; inputs are < 1 MB)
TIME_LIMIT_S = 10.0
KINDS = (".asc", ".trc", ".csv", ".log", ".blf", ".dbc")

ASC_HEAD = ("date Sam Sep 30 15:06:13.191 2017\nbase hex  timestamps absolute\ninternal events logged\n"
            "Begin Triggerblock Sam Sep 30 15:06:13.191 2017\n   0.000000 Start of measurement\n")
TRC_HEAD = ";$FILEVERSION=2.1\n;$STARTTIME=44548.6028595139\n;$COLUMNS=N,O,T,B,I,d,R,L,D\n;\n"
CSV_HEAD = "timestamp,arbitration_id,extended,remote,error,dlc,data\n"


def seed_text(kind: str) -> str:
    """A small valid log of each text format (encoder frames of the bundled database)."""
    if kind == ".asc":
        return ASC_HEAD + "".join(f"   {0.001 * (i + 1):.6f} {1 + i % 2}  {0x181 + i % 3:X}             Rx   d 8 "
                                  + " ".join(f"{(i * 7 + k) % 256:02X}" for k in range(8)) + "\n"
                                  for i in range(12)) + "   0.020000 1  182             Rx   d 8 01 02 03\n" \
            + "   0.021000 CANFD   1 Rx        123                                   1 0 d 12 " \
            + " ".join("AA" for _ in range(12)) + "  0 0 0 0 0 0 0 0\nEnd TriggerBlock\n"
    if kind == ".trc":
        return TRC_HEAD + "".join(f"{i + 1:>7} {1.0 * (i + 1):13.3f} DT {1 + i % 2:>2} {0x181 + i % 3:08X} Rx -  8    "
                                  + " ".join(f"{(i * 5 + k) % 256:02X}" for k in range(8)) + "\n" for i in range(12))
    if kind == ".csv":
        import base64

        return CSV_HEAD + "".join(f"{1767225600 + i * 1e-3!r},0x{0x181 + i % 3:X},0,0,0,8,"
                                  f"{base64.b64encode(bytes(range(i, i + 8))).decode()}\n" for i in range(12))
    if kind == ".log":
        return "".join(f"({1767225600 + i * 1e-3:.6f}) can{i % 2} {0x181 + i % 3:03X}#{i:02X}00112233445566\n"
                       for i in range(12))
    if kind == ".dbc":
        return DBC.read_text()
    raise ValueError(kind)


def seed_blf() -> bytes:
    """A small valid BLF: classic frames in a zlib container, CAN FD 64 objects in a stored one."""
    from rigpipe.io.can.blf_writer import blf_container, blf_fd64_object, blf_header, write_blf
    from rigpipe.io.can.frames import MAX_DATA, FrameArrays

    n = 24
    data = np.zeros((n, MAX_DATA), np.uint8)
    data[:, :8] = (np.arange(n * 8).reshape(n, 8) * 13) % 256
    fr = FrameArrays(time_ns=1767225600_000_000_000 + np.arange(n, dtype=np.int64) * 999_937,
                     arbitration_id=(0x181 + np.arange(n) % 3).astype(np.uint32), is_extended=np.zeros(n, bool),
                     is_fd=np.zeros(n, bool), is_remote=np.zeros(n, bool), is_error=np.zeros(n, bool),
                     dlc=np.full(n, 8, np.uint8), length=np.full(n, 8, np.uint8), data=data,
                     channel=(1 + np.arange(n) % 2).astype(np.int16))
    with tempfile.TemporaryDirectory() as d:
        raw = write_blf(Path(d) / "s.blf", fr).read_bytes()
    fd = blf_fd64_object(0x123, 15, bytes(range(20)), valid=64, ts_ns=30_000_000) \
        + blf_fd64_object(0x123, 9, bytes(range(12)), ts_ns=31_000_000)
    extra = blf_container(fd, method=0)
    body = raw[144:] + extra
    return blf_header(len(body), 144 + len(body), n + 2, 1767225600_000_000_000, 1767225600_031_000_000) + body


# ------------------------------------------------------------------ hand-built BLF objects
T0_NS = 1767225600_000_000_000


def obj(typ: int, body: bytes, ts: int, *, hver: int = 1, flags: int = 2) -> bytes:
    """One object (header version 1 or 2, time flags 2 = 1 ns, 1 = 10 µs), padded to 4 bytes."""
    if hver == 1:
        head = struct.pack("<IHHQ", flags, 0, 0, ts)
    else:
        head = struct.pack("<IBxHQ8x", flags, 0, 0, ts)
    size = 16 + len(head) + len(body)
    return struct.pack("<4sHHII", b"LOBJ", 16 + len(head), hver, size, typ) + head + body + bytes(size % 4)


def can_msg(can_id: int, data: bytes, *, channel: int = 1, ext: bool = False, remote: bool = False,
            dlc: int | None = None) -> bytes:
    return struct.pack("<HBBL8s", channel, 0x80 if remote else 0, len(data) if dlc is None else dlc,
                       can_id | (0x80000000 if ext else 0), data)


def can_fd_msg(can_id: int, data: bytes, dlc_code: int, *, channel: int = 1, edl: bool = True) -> bytes:
    return struct.pack("<HBBLLBBB5x64s", channel, 0, dlc_code, can_id, 0, 0, 1 if edl else 0, len(data), data)


def blf_file(inner: bytes, *, split: int | None = None, method: int = 2, extra: bytes = b"") -> bytes:
    """A BLF whose containers hold ``inner`` cut every ``split`` bytes (mid-object), then ``extra``."""
    from rigpipe.io.can.blf_writer import blf_container, blf_header

    split = split or len(inner) or 1
    body = b"".join(blf_container(inner[i:i + split], method=method) for i in range(0, len(inner), split)) + extra
    return blf_header(len(body), 144 + len(inner), 0, T0_NS, T0_NS) + body


def mixed_inner(n: int = 300, seed: int = 0) -> bytes:
    """Classic, extended, remote, CAN FD (100 and 101), error frames, markers; v1 and v2 headers, 1 ns and 10 µs."""
    from rigpipe.io.can.blf_writer import blf_fd64_object

    rng = np.random.default_rng(seed)
    out = []
    for k in range(n):
        hv = 1 + int(rng.integers(0, 2))
        fl = 2 if rng.random() < 0.7 else 1
        ts = 1000 * k + int(rng.integers(0, 999)) if fl == 2 else 10 * k
        kind = int(rng.integers(0, 7))
        payload = bytes(rng.integers(0, 256, 64, dtype=np.uint8))
        if kind == 0:
            b = can_msg(0x100 + k % 50, payload[:int(rng.integers(0, 9))], channel=1 + k % 3)
            out.append(obj(1, b, ts, hver=hv, flags=fl))
        elif kind == 1:
            b = can_msg(0x18FF0000 + k, payload[:8], ext=True, channel=2)
            out.append(obj(86, b, ts, hver=hv, flags=fl))
        elif kind == 2:
            out.append(obj(1, can_msg(0x7FF, b"", remote=True, dlc=4), ts, hver=hv, flags=fl))
        elif kind == 3:
            code = int(rng.integers(0, 16))
            ln = [0, 1, 2, 3, 4, 5, 6, 7, 8, 12, 16, 20, 24, 32, 48, 64][code]
            out.append(obj(100, can_fd_msg(0x123, payload[:ln], code, edl=bool(k % 5)), ts, hver=hv, flags=fl))
        elif kind == 4:
            code = int(rng.integers(9, 16))
            ln = [12, 16, 20, 24, 32, 48, 64][code - 9]
            o = blf_fd64_object(0x124, code, payload[:ln], channel=1 + k % 2, ts_ns=ts)
            if hv == 2 or fl == 1:        # re-header: blf_fd64_object writes version 1, 1 ns
                o = obj(101, o[32:32 + 40 + ln], ts, hver=hv, flags=fl)
            out.append(o)
        elif kind == 5:
            b = struct.pack("<HHLBBBxLLH2x8s", 1, 0, 0, 0, 0, int(rng.integers(0, 16)), 0, 0x42, 0, payload[:8])
            out.append(obj(73, b, ts, hver=hv, flags=fl))
        else:
            out.append(obj(96, bytes(40) + b"marker", ts, hver=hv, flags=fl))        # GLOBAL_MARKER
    return b"".join(out)


_DB = None


def warm() -> None:
    """Imports and the database, paid once before anything is timed."""
    import can.io.asc  # noqa: F401
    import can.io.blf  # noqa: F401
    import can.io.canutils  # noqa: F401
    import can.io.csv  # noqa: F401
    import can.io.trc  # noqa: F401

    import rigpipe.io.can.readers  # noqa: F401

    database()


def database():
    global _DB
    if _DB is None:
        from rigpipe.io.can.database import load_databases

        _DB = load_databases([DBC])
    return _DB


def check_frames(frames, report: dict) -> None:
    """Counts that add up for one read."""
    n = len(frames)
    assert report["frames"] == n
    assert 0 <= report["short_frames"] <= n and 0 <= report["classic_dlc_over_8"] <= n
    assert report["error_frames"] + report["remote_frames"] <= n
    assert frames.time_ns.dtype == np.int64 and frames.data.shape == (n, 64)
    assert np.all(frames.length <= 64) and np.all(frames.channel >= 0)
    assert np.all(frames.arbitration_id <= 0x1FFFFFFF)
    short = int(((frames.length < frames.dlc) & ~frames.is_remote & ~frames.is_error).sum())
    assert short == report["short_frames"]
    # bytes beyond the present length are zero (never invented payload)
    beyond = np.arange(64)[None, :] >= frames.length[:, None].astype(np.int64)
    assert not frames.data[beyond].any()
    if n:
        from rigpipe.io.can.decode import decode_frames

        res = decode_frames(frames, database())
        st = res.stats
        assert st["decoded_frames"] + st["unknown_frames"] == st["data_frames"]
        for dm in res.messages.values():
            for sig in {s.name for s in dm.decoder.message.signals}:
                v, ok = dm.signal(sig)
                assert v.shape[0] == ok.shape[0] == dm.index.size


def check_log(data: bytes, suffix: str) -> str:
    """One CAN log (``suffix`` ``.asc`` …, also ``.blf``): read strict and with salvage; the invariant.

    Returns ``"ok"`` or the InputError's line.
    """
    from rigpipe.io.can.readers import read_frames

    warm()
    with tempfile.TemporaryDirectory() as d:
        p = Path(d) / f"f{suffix}"
        p.write_bytes(data)
        t = time.perf_counter()
        outcome = []
        for salvage in (False, True):
            try:
                frames, report = read_frames(p, salvage=salvage)
            except InputError as exc:
                msg = str(exc)
                assert msg and "\n" not in msg and str(p.name) in msg, msg
                outcome.append((None, msg))
                continue
            check_frames(frames, report)
            outcome.append((len(frames), "ok"))
        strict, salv = outcome
        if strict[0] is not None:                     # salvage never loses what the strict read kept
            assert salv[0] == strict[0]
        assert time.perf_counter() - t < 2 * TIME_LIMIT_S
        return strict[1]


def check_dbc(text: str) -> str:
    """A DBC text: loaded (then every signal decodes random frames) or an InputError naming the file."""
    from rigpipe.io.can.database import load_databases
    from rigpipe.io.can.decode import decode_frames
    from rigpipe.io.can.frames import MAX_DATA, FrameArrays

    warm()
    with tempfile.TemporaryDirectory() as d:
        p = Path(d) / "x.dbc"
        p.write_text(text, encoding="utf-8", errors="replace")
        t = time.perf_counter()
        try:
            db = load_databases([p])
        except InputError as exc:
            msg = str(exc)
            assert "x.dbc" in msg and "\n" not in msg, msg
            return msg
        rng = np.random.default_rng(0)
        msgs = db.messages[:16]
        n = 8 * max(len(msgs), 1)
        ids = np.array([int(m.frame_id) for m in msgs] * 8 or [0], np.uint32)[:n]
        ext = np.array([bool(m.is_extended_frame) for m in msgs] * 8 or [False], bool)[:n]
        data = rng.integers(0, 256, (ids.size, MAX_DATA), dtype=np.uint8)
        length = rng.integers(0, 65, ids.size).astype(np.uint8)
        data[np.arange(64)[None, :] >= length[:, None].astype(np.int64)] = 0
        fr = FrameArrays(time_ns=np.arange(ids.size, dtype=np.int64), arbitration_id=ids & np.uint32(0x1FFFFFFF),
                         is_extended=ext, is_fd=np.ones(ids.size, bool), is_remote=np.zeros(ids.size, bool),
                         is_error=np.zeros(ids.size, bool), dlc=np.full(ids.size, 64, np.uint8), length=length,
                         data=data, channel=np.ones(ids.size, np.int16))
        res = decode_frames(fr, db)
        for dm in res.messages.values():
            for sig in {s.name for s in dm.decoder.message.signals}:
                dm.signal(sig)
        assert time.perf_counter() - t < TIME_LIMIT_S
        return "ok"


def check(kind: str, data: bytes) -> str:
    """Dispatch on ``kind`` (one of :data:`KINDS`)."""
    if kind == ".dbc":
        return check_dbc(data.decode("utf-8", errors="replace"))
    return check_log(data, kind)
