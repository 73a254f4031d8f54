"""The vectorised ASC and TRC readers (rigpipe.io.can.asc / .trc), frame for frame against python-can.

The truth is python-can's own ``ASCReader`` / ``TRCReader`` (relative float seconds, exact to well
under 1 ns for the ≤ 1e5 s used here, so rounding them to the ns is exact) on every corpus ASC/TRC
log and on logs written by python-can's ``ASCWriter`` / ``TRCWriter`` with odd identifiers, both
buses, CAN FD, remote and error frames. Where rigpipe differs on purpose the difference is asserted:
a TRC 2.x CAN FD ``L`` column (a DLC code, python-can keeps the code; rigpipe the payload bytes).
"""
from __future__ import annotations

import gzip
import os
from pathlib import Path

import numpy as np
import pytest

from rigpipe.errors import InputError
from rigpipe.io.can.asc import AscFrames
from rigpipe.io.can.frames import FrameArrays
from rigpipe.io.can.readers import _asc_reader_cls, _trc_reader_cls, read_frames
from rigpipe.io.can.trc import TrcFrames

ROOT = Path(__file__).resolve().parents[1]
LOGS = Path(os.environ.get("RIGPIPE_TEST_CAN_LOGS") or ROOT.parent / "shared" / "corpus" / "can-logs")
T0 = 1767225600.0                      # 2026-01-01, a realistic epoch (≈ 1.77e18 ns)


def python_can(path: Path) -> tuple[list, object]:
    """python-can's messages (relative seconds) and its reader (rigpipe's exact-start subclass)."""
    cls = _asc_reader_cls() if ".asc" in path.name else _trc_reader_cls()
    f = gzip.open(path, "rt") if path.name.endswith(".gz") else open(path)
    with f:
        r = cls(f)
        return list(r), r


def ours(path: Path, **kw) -> tuple[FrameArrays, AscFrames, list]:
    it = (AscFrames if ".asc" in path.name else TrcFrames)(path, **kw)
    parts = list(it)
    return (FrameArrays.concatenate(parts) if parts else FrameArrays.empty()), it, parts


def assert_same(path: Path, fr: FrameArrays, it, msgs: list, reader, channel_base: int) -> None:
    """Every field of every frame against python-can."""
    assert len(fr) == len(msgs), (path.name, len(fr), len(msgs))
    assert it.start_ns == reader.start_ns
    t = np.array([m.timestamp for m in msgs], np.float64)
    if getattr(reader, "timestamps_format", None) == "relative":
        t = np.cumsum(t)             # python-can hands the deltas on as they are
    want = np.round(t * 1e9).astype(np.int64)
    rel = fr.time_ns - (it.start_ns or 0)
    # python-can's float seconds < 1e5 s carry < 1e-11 s error: rounding to the ns is exact
    assert np.array_equal(rel, want), (path.name, rel[:3], want[:3])
    assert fr.arbitration_id.tolist() == [m.arbitration_id for m in msgs]
    assert fr.is_extended.tolist() == [m.is_extended_id for m in msgs]
    assert fr.is_fd.tolist() == [m.is_fd for m in msgs]
    assert fr.is_remote.tolist() == [m.is_remote_frame for m in msgs]
    assert fr.is_error.tolist() == [m.is_error_frame for m in msgs]
    assert fr.channel.tolist() == [0 if m.channel is None else m.channel + channel_base for m in msgs]
    assert fr.dlc.tolist() == [8 if not m.is_fd and m.dlc > 8 else m.dlc for m in msgs]
    for i, m in enumerate(msgs):
        n = int(fr.length[i])
        assert bytes(fr.data[i, :n]) == bytes(m.data), (path.name, i)
        assert not fr.data[i, n:].any()


def check(path: Path, **kw):
    fr, it, parts = ours(path, **kw)
    msgs, reader = python_can(path)
    assert_same(path, fr, it, msgs, reader, 1 if ".asc" in path.name else 0)
    return fr, it, parts


# ------------------------------------------------------------------ the corpus
def _corpus():
    if not LOGS.is_dir():
        return []
    return sorted(p.name for p in LOGS.iterdir() if p.name.endswith((".asc", ".asc.gz", ".trc")))


@pytest.mark.parametrize("name", _corpus() or ["(corpus absent)"])
def test_every_corpus_text_log_frame_for_frame(name):
    if not LOGS.is_dir():
        pytest.skip("shared corpus of CAN logs absent")
    fr, it, _ = check(LOGS / name)
    got, rep = read_frames(LOGS / name)           # read_frames dispatches to the same reader
    assert np.array_equal(got.time_ns, fr.time_ns) and rep["frames"] == len(fr)
    key = "asc" if ".asc" in name else "trc"
    assert rep[key]["unknown_lines"] == 0, rep[key]
    if name == "logfile.asc":                     # the kinds of non-frame lines, counted with their first line
        lines = rep["asc"]["lines"]
        assert lines["statistic"] == 6 and lines["j1939_transport"] == 2 and lines["chip_status"] == 3
        assert rep["asc"]["first_line"]["statistic"] == 10
    if name == "test_CanMessage_V1_1.trc":
        assert rep["trc"]["lines"] == {"type_Warng": 1} and rep["trc"]["first_line"]["type_Warng"] == 16


# ------------------------------------------------------------------ python-can's writers
def _messages(n: int, seed: int, fd: bool = True):
    import can

    rng = np.random.default_rng(seed)
    fd_lens = [0, 1, 2, 3, 4, 5, 6, 7, 8, 12, 16, 20, 24, 32, 48, 64]
    t = T0 + np.cumsum(rng.exponential(3.7e-4, n))           # odd, irregular spacing
    out = []
    for i in range(n):
        kind = rng.integers(0, 20)
        ext = bool(rng.integers(0, 2))
        ident = int(rng.integers(0, 1 << 29 if ext else 1 << 11))
        ch = int(rng.integers(0, 2))
        if kind == 0:
            out.append(can.Message(timestamp=t[i], is_error_frame=True, channel=ch))
        elif kind == 1:
            out.append(can.Message(timestamp=t[i], arbitration_id=ident, is_extended_id=ext, is_remote_frame=True,
                                   dlc=int(rng.integers(0, 9)), channel=ch))
        elif kind < 6 and fd:
            ln = fd_lens[int(rng.integers(0, 16))]
            out.append(can.Message(timestamp=t[i], arbitration_id=ident, is_extended_id=ext, is_fd=True,
                                   bitrate_switch=bool(rng.integers(0, 2)), channel=ch,
                                   data=rng.integers(0, 256, ln, dtype=np.uint8).tobytes()))
        else:
            ln = int(rng.integers(0, 9))
            out.append(can.Message(timestamp=t[i], arbitration_id=ident, is_extended_id=ext, channel=ch,
                                   data=rng.integers(0, 256, ln, dtype=np.uint8).tobytes()))
    return out


def test_asc_writer_log_frame_for_frame_in_small_batches(tmp_path):
    import can

    p = tmp_path / "w.asc"
    w = can.ASCWriter(str(p))
    for m in _messages(3000, 7):
        w.on_message_received(m)
    w.stop()
    fr, it, parts = check(p)
    assert it.report["error_frames"] > 50 and it.report["remote_frames"] > 50 and fr.is_fd.sum() > 300
    # tiny chunks (lines cut at every chunk boundary) and batches: the same frames, bounded batches
    fr2, _, parts2 = check(p, batch_frames=97, chunk_bytes=1024)
    assert max(len(x) for x in parts2) <= 97 and len(parts2) > 3000 // 97
    for k in ("time_ns", "arbitration_id", "data", "dlc", "length", "channel", "is_fd"):
        assert np.array_equal(getattr(fr, k), getattr(fr2, k)), k
    gz = tmp_path / "w.asc.gz"                     # and gzipped
    gz.write_bytes(gzip.compress(p.read_bytes()))
    fr3, _, _ = check(gz)
    assert np.array_equal(fr3.data, fr.data)


def test_trc_writer_log_frame_for_frame(tmp_path):
    import can

    for version in (can.io.trc.TRCFileVersion.V1_0, can.io.trc.TRCFileVersion.V2_1):
        p = tmp_path / f"w{version.name}.trc"
        w = can.TRCWriter(str(p))
        w.file_version = version
        for m in _messages(2000, 3, fd=False):
            if not (m.is_error_frame or m.is_remote_frame):   # TRCWriter writes neither
                w.on_message_received(m)
        w.stop()
        fr, it, _ = check(p, batch_frames=101, chunk_bytes=2048)
        assert len(fr) > 1700          # 2000 drawn, minus error and remote frames (~10 %)


def test_asc_base_dec_and_relative_timestamps(tmp_path):
    p = tmp_path / "dec.asc"
    p.write_text("date Thu Jan 1 12:00:00.000 am 2026\nbase dec  timestamps relative\ninternal events logged\n"
                 "Begin Triggerblock Thu Jan 1 00:00:00.000 am 2026\n"
                 "   0.000137 1  1000x   Rx   d 3 255 16 7\n"
                 "   0.250001 2  291     Tx   d 2 1 2\n"
                 "   1.000000003 1  291     Tx   d 1 9\n"
                 "End TriggerBlock\n")
    fr, it, _ = check(p)
    assert fr.arbitration_id.tolist() == [1000, 291, 291] and fr.data[0, :3].tolist() == [255, 16, 7]
    # the deltas summed exactly in int ns: 137 µs, +250.001 ms, +1.000000003 s
    assert (fr.time_ns - it.start_ns).tolist() == [137_000, 250_138_000, 1_250_138_003]
    assert it.report["asc"]["base"] == "dec" and it.report["asc"]["timestamps"] == "relative"
    assert it.start_ns == 1767225600_000_000_000        # the date line, to the ms, as UTC


def test_asc_without_events_line_python_can_swallows_the_first_frame(tmp_path):
    """python-can's header loop consumes the first line that is not a header line: with no
    ``internal events logged`` line, that is the first frame, lost without a word. rigpipe keeps it."""
    p = tmp_path / "noev.asc"
    p.write_text("date Thu Jan 1 12:00:00.000 am 2026\nbase hex  timestamps absolute\n"
                 "   1.000000 1  123   Rx   d 2 01 02\n   1.100000 1  124   Rx   d 1 0A\n")
    fr, it, _ = ours(p)
    msgs, _ = python_can(p)
    assert fr.arbitration_id.tolist() == [0x123, 0x124] and [m.arbitration_id for m in msgs] == [0x124]


def test_short_frames_kept_and_counted_as_before(tmp_path):
    p = tmp_path / "short.asc"
    p.write_text("date Thu Jan 1 12:00:00.000 am 2026\nbase hex  timestamps absolute\ninternal events logged\n"
                 "   1.000000 1  123   Rx   d 8 01 02 03\n"
                 "   1.100000 1  124   Rx   d 2 0A 0B\n")
    fr, it, _ = check(p)                                # python-can keeps the 3 bytes too
    assert fr.length.tolist() == [3, 2] and fr.dlc.tolist() == [8, 2]
    assert it.report["short_frames"] == 1 and "3 data bytes, DLC 8" in it.report["short_examples"][0]
    q = tmp_path / "short.trc"
    q.write_text(";$FILEVERSION=2.1\n;$STARTTIME=46023.5\n;$COLUMNS=N,O,T,B,I,d,R,L,D\n"
                 "      1     17535.400 DT 1  00000100 Tx -  8    00 11 22\n"
                 "      2     17535.500 FD 2  00000101 Rx -  9    A0 A1 A2 A3 A4 A5 A6 A7 A8 A9 AA AB\n")
    fr, it, _ = ours(q)
    msgs, reader = python_can(q)
    assert fr.length.tolist() == [3, 12] and [len(m.data) for m in msgs] == [3, 12]
    # CAN FD: L holds the DLC code 9 = 12 bytes (ISO 11898-1 Table 5); python-can keeps the code
    assert fr.dlc.tolist() == [8, 12] and [m.dlc for m in msgs] == [8, 9]
    assert it.report["short_frames"] == 1 and fr.channel.tolist() == [1, 2]
    assert fr.time_ns[0] - it.start_ns == 17_535_400_000 and it.start_ns == reader.start_ns


def test_unknown_and_damaged_lines_named(tmp_path):
    head = "date Thu Jan 1 12:00:00.000 am 2026\nbase hex  timestamps absolute\n"
    p = tmp_path / "odd.asc"
    p.write_text(head + "   1.000000 1  123   Rx   d 2 01 02\n%%% what is this\n   2.000000 1  124   Rx   d 1 05\n")
    fr, rep = read_frames(p)
    assert len(fr) == 2 and rep["asc"]["lines"]["unknown"] == 1 and rep["asc"]["first_line"]["unknown"] == 4
    assert rep["unparsed_lines"] == 1 and any("line 4" in w for w in rep["warnings"])
    bad = tmp_path / "bad.asc"                     # a frame line whose data byte is not a byte
    bad.write_text(head + "   1.000000 1  123   Rx   d 2 01 02\n   1.500000 1  123   Rx   d 2 01 1FF\n")
    with pytest.raises(InputError, match=r"bad.asc:4: cannot parse the ASC frame line") as e:
        read_frames(bad)
    assert "\n" not in str(e.value)
    fr, rep = read_frames(bad, salvage=True)
    assert len(fr) == 1 and rep["asc"]["lines"]["bad_frame"] == 1
    big = tmp_path / "id.asc"                      # an identifier beyond 29 bits
    big.write_text(head + "   1.000000 1  3FFFFFFFx   Rx   d 1 01\n")
    with pytest.raises(InputError, match=r"id.asc:3: frame 1: identifier 0x3FFFFFFF does not fit 29 bits"):
        read_frames(big)


def test_can_ingest_streams_asc_like_frames(tmp_path):
    """CanLogReader decodes an ASC batch by batch; the channels equal those from the whole frames."""
    from rigpipe.io.can.channels import channels_from_frames
    from rigpipe.io.can.readers import CanLogReader
    from rigpipe.rig import parse_rig

    rec = ROOT / "recordings"
    toml = next(iter(sorted(rec.glob("can_rig*.rig.toml"))), None) if rec.is_dir() else None
    blf = rec / "can_rig.blf"
    if toml is None or not blf.exists():
        pytest.skip("bundled CAN recording absent")
    import can

    p = tmp_path / "can_rig.asc"
    w = can.ASCWriter(str(p))
    for m in can.BLFReader(str(blf)):
        w.on_message_received(m)
    w.stop()
    (tmp_path / "can_rig.rig.toml").write_text(toml.read_text())
    for f in rec.iterdir():
        if f.suffix.lower() in (".dbc", ".kcd", ".sym"):
            (tmp_path / f.name).write_bytes(f.read_bytes())
    rig = parse_rig(toml.read_text(), str(tmp_path / "can_rig.rig.toml"), base_dir=tmp_path)
    reader = CanLogReader(p)
    reader.BATCH_FRAMES = 333
    streamed = reader.read(rig)
    frames, report = read_frames(p)
    whole = channels_from_frames(frames, rig, report, rig_dir=tmp_path, source=str(p), rig_toml=toml.read_text())
    assert [c.name for c in streamed.channels] == [c.name for c in whole.channels] and streamed.channels
    for a, b in zip(streamed.channels, whole.channels):
        assert np.array_equal(a.time_ns, b.time_ns)
        for k in a.columns:
            assert np.array_equal(a.columns[k], b.columns[k], equal_nan=True), (a.name, k)


# ------------------------------------------------------------------ fuzz: truncation and corruption
def _seed_log(suffix: str) -> bytes:
    """A small log written by python-can's own writer (with FD, remote and error frames for ASC)."""
    import tempfile

    import can

    with tempfile.TemporaryDirectory() as d:
        p = Path(d) / f"s{suffix}"
        w = can.ASCWriter(str(p)) if suffix == ".asc" else can.TRCWriter(str(p))
        for m in _messages(60, 11, fd=suffix == ".asc"):
            if suffix == ".asc" or not (m.is_error_frame or m.is_remote_frame):
                w.on_message_received(m)
        w.stop()
        return p.read_bytes()


@pytest.mark.parametrize("suffix", [".asc", ".trc"])
def test_truncated_or_corrupted_text_is_input_error_or_salvage(suffix, tmp_path):
    """Random truncation and byte corruption: a one-line InputError naming the file, or frames whose counts
    add up (salvage: with the damaged lines counted) — never another exception."""
    hypothesis = pytest.importorskip("hypothesis")
    from hypothesis import HealthCheck, given, settings
    from hypothesis import strategies as st

    seed = _seed_log(suffix)
    p = tmp_path / f"f{suffix}"

    @settings(max_examples=60, deadline=None, database=None, derandomize=True,
              suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture])
    @given(st.integers(0, len(seed)), st.lists(st.tuples(st.integers(0, len(seed) - 1), st.integers(0, 255)),
                                               max_size=8))
    def prop(cut, flips):
        b = bytearray(seed[:cut])
        for at, v in flips:
            if at < len(b):
                b[at] = v
        p.write_bytes(bytes(b))
        for salvage in (False, True):
            try:
                fr, rep = read_frames(p, salvage=salvage)
            except InputError as exc:
                msg = str(exc)
                assert "\n" not in msg and p.name in msg, msg
                continue
            assert rep["frames"] == len(fr) <= 60
            assert int(fr.short.sum()) == rep["short_frames"]
            assert not fr.data[np.arange(64)[None, :] >= fr.length[:, None].astype(np.int64)].any()
            if not flips and cut == len(seed):
                assert len(fr) > 40 and not rep["warnings"]

    prop()
