"""The vectorised BLF reader (rigpipe.io.can.blf), frame for frame against python-can's ``BLFReader``.

The truth is python-can's own object parser (``can.BLFReader``, iterated with its start time set
to 0 so that its float seconds are relative and exact to well under 1 ns), on the corpus logs,
the bundled recording, logs written by python-can's ``BLFWriter`` (which splits objects across
128 KiB containers), rigpipe's ``write_blf``, and hand-built files (object header version 2,
10 µs time stamps, CAN FD 64 objects, containers cut at odd bytes, stored and zlib). Where the
two differ on purpose (python-can's zero padding of short CAN FD 64 payloads, objects too small
for their fields, silent truncation) the difference is asserted here.
"""
from __future__ import annotations

import struct
import sys
import zlib
from pathlib import Path

import numpy as np
import pytest

from rigpipe.errors import InputError
from rigpipe.io.can.blf import BATCH_FRAMES, BlfFrames, blf_integrity
from rigpipe.io.can.blf_writer import blf_fd64_object, write_blf
from rigpipe.io.can.frames import MAX_DATA, FrameArrays
from rigpipe.io.can.readers import read_frames

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _fuzz_can import blf_file, can_msg, mixed_inner, obj  # noqa: E402  (hand-built BLF objects)

ROOT = Path(__file__).resolve().parents[1]
LOGS = Path(__import__("os").environ.get("RIGPIPE_TEST_CAN_LOGS") or ROOT.parent / "shared" / "corpus" / "can-logs")
REC = ROOT / "recordings" / "can_rig.blf"
T0 = 1767225600.0
T0_NS = 1767225600_000_000_000


# ------------------------------------------------------------------ the truth: python-can
def python_can(path: Path) -> list:
    """python-can's messages with relative float seconds (start time set to 0)."""
    import can

    r = can.BLFReader(str(path))
    r.start_timestamp = 0.0
    try:
        return list(r)
    finally:
        r.stop()


def python_can_count(path: Path) -> int:
    """Frames python-can yields before it stops (silently, or with struct.error on a stray tail)."""
    import can

    n = 0
    try:
        for _ in can.BLFReader(str(path)):
            n += 1
    except struct.error:
        pass
    return n


def ours(path: Path, **kw) -> tuple[FrameArrays, BlfFrames, list]:
    it = BlfFrames(path, **kw)
    parts = list(it)
    return (FrameArrays.concatenate(parts) if parts else FrameArrays.empty()), it, parts


def assert_same_as_python_can(path: Path, fr: FrameArrays, start_ns: int | None, msgs: list) -> int:
    """Every field of every frame; returns the number of CAN FD 64 frames python-can zero-padded."""
    assert len(fr) == len(msgs), (path.name, len(fr), len(msgs))
    rel = fr.time_ns - (start_ns or 0)
    # python-can's relative float seconds are exact to their ulp: for ≤ 1e5 s (< 1e-11 s) rounding to the ns
    # is exact; the corpus has a stamp of 2.5e9 s (ulp 477 ns), compared to that ulp
    ts = np.array([m.timestamp for m in msgs], np.float64)
    want = np.array([round(m.timestamp * 1e9) for m in msgs], np.int64)
    assert np.all(np.abs(rel - want) <= np.floor(np.spacing(ts) * 1e9)), (path.name, rel[:3], want[:3])
    small = ts < 1e5
    assert np.array_equal(rel[small], want[small])
    assert fr.arbitration_id.tolist() == [m.arbitration_id for m in msgs]
    assert fr.is_extended.tolist() == [m.is_extended_id for m in msgs]
    assert fr.is_remote.tolist() == [m.is_remote_frame for m in msgs]
    assert fr.is_error.tolist() == [m.is_error_frame for m in msgs]
    assert fr.is_fd.tolist() == [m.is_fd for m in msgs]
    assert fr.channel.tolist() == [m.channel + 1 for m in msgs]        # python-can reads 1-based as 0-based
    # classic CAN DLC codes 9..15 mean 8 bytes (ISO 11898-1); python-can passes the raw code
    assert fr.dlc.tolist() == [8 if not m.is_fd and m.dlc > 8 else min(m.dlc, 64) for m in msgs]
    padded = 0
    for i, m in enumerate(msgs):
        n = int(fr.length[i])
        got, want = bytes(fr.data[i, :n]), bytes(m.data)
        if len(want) > n:            # python-can's zero padding (its issue 1905): only zeros beyond ours
            assert want[:n] == got and not want[n:].strip(b"\x00"), (path.name, i)
            padded += 1
        else:
            assert got == want, (path.name, i)
        assert not fr.data[i, n:].any()
    return padded


def check_file(path: Path, **kw) -> tuple[FrameArrays, BlfFrames]:
    fr, it, _ = ours(path, **kw)
    assert_same_as_python_can(path, fr, it.start_ns, python_can(path))
    return fr, it


# ------------------------------------------------------------------ the corpus and the recording
def _corpus_blfs():
    if not LOGS.is_dir():
        return []
    return sorted(p.name for p in LOGS.iterdir() if p.name.endswith(".blf"))


@pytest.mark.parametrize("name", _corpus_blfs() or ["(corpus absent)"])
def test_every_corpus_blf_frame_for_frame(name):
    if not LOGS.is_dir():
        pytest.skip("shared corpus of CAN logs absent")
    fr, it = check_file(LOGS / name)
    # and the same frames through read_frames (the report adds up)
    got, rep = read_frames(LOGS / name)
    assert np.array_equal(got.time_ns, fr.time_ns) and rep["frames"] == len(fr)


def test_bundled_recording_frame_for_frame():
    if not REC.exists():
        pytest.skip("recordings/can_rig.blf absent")
    fr, it = check_file(REC)
    assert len(fr) == it.report["frames"] > 4000 and it.start_ns is not None
    # in batches of 100 frames: same frames, each batch bounded
    fr2, _, parts = ours(REC, batch_frames=100)
    assert max(len(p) for p in parts) <= 100 and len(parts) >= len(fr) // 100
    assert np.array_equal(fr2.time_ns, fr.time_ns) and np.array_equal(fr2.data, fr.data)


# ------------------------------------------------------------------ writers
def _pc_messages(n=6000, seed=1):
    import can

    rng = np.random.default_rng(seed)
    fd_lens = [0, 1, 2, 3, 4, 5, 6, 7, 8, 12, 16, 20, 24, 32, 48, 64]
    out = []
    for k in range(n):
        t = T0 + k * 0.000731 + float(rng.integers(0, 1000)) * 1e-9
        kind = k % 7
        ext = k % 3 == 0
        cid = (0x18DA0000 + k) if ext else (0x100 + k % 0x700)
        if kind == 5:
            out.append(can.Message(timestamp=t, arbitration_id=cid, is_extended_id=ext, is_error_frame=True,
                                   channel=k % 3, dlc=0))
        elif kind == 6:
            out.append(can.Message(timestamp=t, arbitration_id=cid, is_extended_id=ext, is_remote_frame=True,
                                   dlc=k % 9, channel=k % 3))
        elif kind in (3, 4):
            ln = fd_lens[k % 16]
            out.append(can.Message(timestamp=t, arbitration_id=cid, is_extended_id=ext, is_fd=True,
                                   bitrate_switch=bool(k % 2), data=bytes(rng.integers(0, 256, ln, dtype=np.uint8)),
                                   channel=k % 3))
        else:
            out.append(can.Message(timestamp=t, arbitration_id=cid, is_extended_id=ext,
                                   data=bytes(rng.integers(0, 256, k % 9, dtype=np.uint8)), channel=k % 3))
    return out


@pytest.mark.parametrize("level", [0, -1])
def test_python_can_writer_logs_compressed_and_stored(tmp_path, level):
    """python-can's BLFWriter cuts its 128 KiB containers mid-object; markers are counted, not read."""
    import can

    p = tmp_path / f"pc{level}.blf"
    msgs = _pc_messages()
    with can.BLFWriter(str(p), compression_level=level) as w:
        for k, m in enumerate(msgs):
            w.on_message_received(m)
            if k % 500 == 0:
                w.log_event("marker", m.timestamp)
    fr, it = check_file(p)
    assert it.report["blf"]["objects"] >= 3            # several containers: objects straddle them
    assert it.report["blf"]["object_types"][96] == 12 and "GLOBAL_MARKER ×12" in " ".join(it.report["warnings"])
    # absolute: the header's start (ms) + the exact relative ns
    assert abs(int(fr.time_ns[0]) - round(msgs[0].timestamp * 1e9)) <= 1_000_000
    fr3, _, parts = ours(p, batch_frames=777)
    assert max(map(len, parts)) <= 777 and np.array_equal(fr3.data, fr.data)


def test_rigpipe_writer_round_trip_exact(tmp_path):
    n = 50_000
    rng = np.random.default_rng(5)
    data = np.zeros((n, MAX_DATA), np.uint8)
    ln = rng.integers(0, 9, n).astype(np.uint8)
    data[:, :8] = rng.integers(0, 256, (n, 8), dtype=np.uint8)
    data[np.arange(MAX_DATA)[None, :] >= ln[:, None]] = 0
    t = T0_NS + 123 + np.cumsum(rng.integers(1, 2_000_000, n)).astype(np.int64)
    fr = FrameArrays(time_ns=t, arbitration_id=rng.integers(0, 0x800, n).astype(np.uint32),
                     is_extended=np.zeros(n, bool), is_fd=np.zeros(n, bool), is_remote=np.zeros(n, bool),
                     is_error=np.zeros(n, bool), dlc=ln, length=ln, data=data,
                     channel=rng.integers(1, 5, n).astype(np.int16))
    for level in (6, 0):
        p = write_blf(tmp_path / f"w{level}.blf", fr, compression_level=level)
        got, it = check_file(p)
        assert np.array_equal(got.time_ns, fr.time_ns)     # ns-exact (a float epoch could not hold it)
        assert np.array_equal(got.data, fr.data) and np.array_equal(got.channel, fr.channel)
        assert np.array_equal(got.length, fr.length) and it.report["short_frames"] == 0


@pytest.mark.parametrize("split, method", [(None, 2), (997, 2), (61, 0), (1, 2)])
def test_hand_built_v1_v2_10us_fd_split_mid_object(tmp_path, split, method):
    """Header versions 1 and 2, 1 ns and 10 µs stamps, all frame types, containers cut at odd bytes."""
    inner = mixed_inner(300 if split != 1 else 40)
    p = tmp_path / "hand.blf"
    p.write_bytes(blf_file(inner, split=split, method=method))
    fr, it = check_file(p, batch_frames=37)
    assert it.report["blf"]["object_types"].get(96, 0) > 0 and it.report["blf"]["non_can_objects"] > 0
    assert it.report["error_frames"] == int(fr.is_error.sum()) > 0 and fr.is_fd.any() and fr.is_remote.any()
    assert not it.report["blf"]["truncated"]


def test_top_level_objects_outside_containers_are_counted(tmp_path):
    inner = b"".join(obj(1, can_msg(0x10, bytes([k])), 1000 * k) for k in range(10))
    lone = obj(65, b"application text", 5)                     # APP_TEXT beside the containers
    p = tmp_path / "top.blf"
    p.write_bytes(blf_file(inner, split=100, extra=lone))
    fr, it = check_file(p)
    assert it.report["blf"]["object_types"] == {1: 10, 65: 1}
    assert any("APP_TEXT ×1" in w for w in it.report["warnings"])


# ------------------------------------------------------------------ where python-can is wrong
def test_fd64_short_payload_kept_short_python_can_pads(tmp_path):
    objs = blf_fd64_object(0x123, 15, bytes(range(1, 21)), valid=64, ts_ns=1000) \
        + blf_fd64_object(0x123, 15, bytes(range(1, 65)), ts_ns=2000)
    p = tmp_path / "fd.blf"
    p.write_bytes(blf_file(objs))
    fr, it, _ = ours(p)
    msgs = python_can(p)
    assert [len(m.data) for m in msgs] == [64, 64]                  # python-can: zero padded
    assert fr.length.tolist() == [20, 64] and it.report["short_frames"] == 1
    assert assert_same_as_python_can(p, fr, it.start_ns, msgs) == 1


def test_object_too_small_for_its_fields_is_counted_not_read(tmp_path):
    """python-can reads the 16 CAN_MESSAGE field bytes of a 40-byte object into the next object."""
    good = [obj(1, can_msg(0x10 + k, bytes([k] * 8)), 1000 * k) for k in range(4)]
    small = struct.pack("<4sHHII", b"LOBJ", 32, 1, 40, 1) + struct.pack("<IHHQ", 2, 0, 0, 1500) + bytes(8)
    p = tmp_path / "small.blf"
    p.write_bytes(blf_file(good[0] + good[1] + small + good[2] + good[3]))
    fr, it, _ = ours(p)
    assert fr.arbitration_id.tolist() == [0x10, 0x11, 0x12, 0x13]
    assert it.report["blf"]["too_small"] == {1: 1} and any("too small" in w for w in it.report["warnings"])
    assert len(python_can(p)) == 5                                   # python-can: one frame made of the next


def test_unknown_header_version_counted(tmp_path):
    bad = bytearray(obj(1, can_msg(0x10, b"\x01"), 5))
    struct.pack_into("<H", bad, 6, 3)
    inner = obj(1, can_msg(0x11, b"\x02"), 1) + bytes(bad) + obj(1, can_msg(0x12, b"\x03"), 9)
    p = tmp_path / "hv.blf"
    p.write_bytes(blf_file(inner))
    fr, it = check_file(p)                                            # python-can skips it (with a log line)
    assert fr.arbitration_id.tolist() == [0x11, 0x12] and it.report["blf"]["unknown_header_version"] == 1
    assert any("unknown object header version" in w for w in it.report["warnings"])


def test_every_truncation_salvages_the_complete_frames_python_can_is_silent(tmp_path):
    """Cut a 2-container file at every 7th byte: python-can returns fewer frames without a word;
    here strict = one InputError with the byte, salvage = exactly python-can's frames (a prefix) + a warning."""
    inner = mixed_inner(120, seed=3)
    raw = blf_file(inner, split=len(inner) // 2 + 5)
    full = tmp_path / "full.blf"
    full.write_bytes(raw)
    ref, _, _ = ours(full)
    for cut in range(150, len(raw) - 1, 7):
        p = tmp_path / "cut.blf"
        p.write_bytes(raw[:cut])
        with pytest.raises(InputError, match=r"cut\.blf: (truncated BLF at byte \d+|no frame could be read)"):
            list(BlfFrames(p))
        try:
            fr, it, _ = ours(p, salvage=True)
        except InputError as exc:
            assert "no frame could be read before the break" in str(exc)
            assert python_can_count(p) == 0
            continue
        n = len(fr)
        assert n == python_can_count(p) and 0 < n <= len(ref), cut
        assert np.array_equal(fr.time_ns, ref.time_ns[:n]) and np.array_equal(fr.data, ref.data[:n])
        assert any("truncated BLF at byte" in w for w in it.report["warnings"])


def test_damaged_inner_signature_names_the_container(tmp_path):
    inner = mixed_inner(200, seed=4)
    raw = bytearray(blf_file(inner, method=0, split=2000))
    ok = tmp_path / "ok.blf"
    ok.write_bytes(bytes(raw))
    ref, _, _ = ours(ok)
    # the first LOBJ of the objects inside the second container (stored: bytes as in the file)
    c2 = 144 + struct.unpack_from("<I", raw, 144 + 8)[0]
    c2 += c2 % 4
    j = raw.index(b"LOBJ", c2 + 32 + 8)
    raw[j:j + 4] = b"XXXX"
    p = tmp_path / "dam.blf"
    p.write_bytes(bytes(raw))
    with pytest.raises(InputError, match=rf"truncated BLF at byte {c2}: no object signature LOBJ"):
        read_frames(p)
    fr, rep = read_frames(p, salvage=True)
    n = len(fr)          # every complete frame before the damaged object (some of the 2nd container too)
    assert 0 < n < len(ref) and np.array_equal(fr.time_ns, ref.time_ns[:n]) and np.array_equal(fr.data, ref.data[:n])
    assert rep["blf"]["corrupt"] and rep["blf"]["at_byte"] == c2
    assert blf_integrity(p)["truncated"]


def test_batches_are_bounded(tmp_path):
    """A log of 300 k frames in batches of ≤ BATCH_FRAMES: no batch larger, the sum is every frame."""
    n = 300_000
    data = np.zeros((n, MAX_DATA), np.uint8)
    data[:, :8] = 7
    fr = FrameArrays(time_ns=T0_NS + np.arange(n, dtype=np.int64) * 1000, arbitration_id=np.full(n, 0x181, np.uint32),
                     is_extended=np.zeros(n, bool), is_fd=np.zeros(n, bool), is_remote=np.zeros(n, bool),
                     is_error=np.zeros(n, bool), dlc=np.full(n, 8, np.uint8), length=np.full(n, 8, np.uint8),
                     data=data, channel=np.ones(n, np.int16))
    p = write_blf(tmp_path / "big.blf", fr)
    sizes = [len(b) for b in BlfFrames(p)]
    assert sum(sizes) == n and max(sizes) <= BATCH_FRAMES and len(sizes) >= n // BATCH_FRAMES


def test_gz_blf_and_zlib_of_a_container(tmp_path):
    import gzip

    inner = mixed_inner(100, seed=9)
    raw = blf_file(inner, split=333)
    p = tmp_path / "x.blf"
    p.write_bytes(raw)
    q = tmp_path / "x.blf.gz"
    q.write_bytes(gzip.compress(raw))
    a, _, _ = ours(p)
    b, _, _ = ours(q)
    assert np.array_equal(a.time_ns, b.time_ns) and np.array_equal(a.data, b.data) and len(a) > 50
    assert zlib.decompress(zlib.compress(inner)) == inner          # (the container bytes are plain zlib)


# ------------------------------------------------------------------ streaming into channels
def _same_channels(a, b):
    assert [c.name for c in a] == [c.name for c in b]
    for x, y in zip(a, b):
        assert np.array_equal(x.time_ns, y.time_ns), x.name
        assert x.columns.keys() == y.columns.keys() and all(np.array_equal(x.columns[k], y.columns[k]) for k in x.columns)
        assert (x.blocks is None) == (y.blocks is None) and (x.blocks is None or np.array_equal(x.blocks, y.blocks))
        assert x.meta == y.meta and x.unit == y.unit and x.kind == y.kind


def test_blf_decoded_batch_by_batch_equals_the_whole_file(tmp_path):
    """read() of a BLF decodes per batch (frames never all held): channels, counts and warnings equal
    those of decoding the whole file's frames at once; iter_blocks' fragments put together equal read()."""
    from rigpipe.io.can.channels import channels_from_frames
    from rigpipe.io.can.readers import CanLogReader
    from rigpipe.rig import load_rig

    if not REC.exists():
        pytest.skip("recordings/can_rig.blf absent")
    rig = load_rig(REC.with_name("can_rig.rig.toml"))
    reader = CanLogReader(REC)
    fr, rep = read_frames(REC)
    whole = channels_from_frames(fr, rig, rep, rig_dir=REC.parent, source=str(REC),
                                 rig_toml=reader.read_rig_toml(), salvage=False)
    reader.BATCH_FRAMES = 97                      # ~44 batches: frame counters, clocks, counts across batches
    streamed = reader.read(rig)
    _same_channels(streamed.channels, whole.channels)
    assert streamed.unknown == whole.unknown and streamed.warnings == whole.warnings
    assert streamed.stats == whole.stats
    reader.FRAGMENT_SAMPLES = 300
    frags = list(reader.iter_blocks(rig))
    assert max(f.time_ns.size for f in frags) <= 300 and reader.read_info.channels == []
    assert reader.read_info.unknown == whole.unknown
    for c in whole.channels:
        mine = [f for f in frags if f.name == c.name]
        t = np.concatenate([f.time_ns for f in mine])
        assert np.array_equal(t, c.time_ns) and all(np.all(np.diff(f.time_ns) >= 0) for f in mine)
        for k in c.columns:
            assert np.array_equal(np.concatenate([f.columns[k] for f in mine]), c.columns[k])
