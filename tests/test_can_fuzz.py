"""Property-based tests (hypothesis) of the CAN parsers: ASC/TRC/CSV/candump text, BLF objects, DBC text.

Invariant (tests/_fuzz_can.py): success or a one-line InputError naming the file, never another
exception; < 10 s per input; counts that add up; here also memory: the traced peak of one input
stays under 256 MiB (inputs < 1 MB). Failing cases found are kept in tests/data/fuzz/can/ and
replayed by test_regression_files.
"""
from __future__ import annotations

import struct
import sys
import tracemalloc
from pathlib import Path

import pytest

hypothesis = pytest.importorskip("hypothesis")
from hypothesis import HealthCheck, given, settings  # noqa: E402
from hypothesis import strategies as st  # noqa: E402

sys.path.insert(0, str(Path(__file__).resolve().parent))
import _fuzz_can as F  # noqa: E402

REG = Path(__file__).resolve().parent / "data" / "fuzz" / "can"
MEM_LIMIT = 256 << 20
SETTINGS = settings(max_examples=40, deadline=None, database=None, derandomize=True,
                    suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large])


def _bounded(kind: str, data: bytes) -> str:
    assert len(data) < 1_000_000
    tracemalloc.start()
    try:
        out = F.check(kind, data)
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    assert peak < MEM_LIMIT, peak
    return out


_hex = st.text("0123456789ABCDEFabcdefx", min_size=0, max_size=24)
_num = st.one_of(st.integers(-10, 10 ** 12).map(str), st.floats(allow_nan=True, allow_infinity=True).map(repr),
                 st.sampled_from(["", "-", "1e999", "99999999999999999999", "nan", "0x10", "٣"]))


@st.composite
def text_line(draw, kind: str) -> str:
    nbytes = draw(st.integers(0, 70))
    data = " ".join(draw(st.lists(_hex, min_size=nbytes, max_size=nbytes)))
    if kind == ".asc":
        return (f"   {draw(_num)} {draw(_num)}  {draw(_hex)}{draw(st.sampled_from(['', 'x']))}  "
                f"{draw(st.sampled_from(['Rx', 'Tx', 'R']))}   {draw(st.sampled_from(['d', 'r', 'x']))} "
                f"{draw(_hex)} {data}")
    if kind == ".trc":
        return (f"{draw(_num):>7} {draw(_num):>13} {draw(st.sampled_from(['DT', 'FD', 'RR', 'ER', 'XX']))} "
                f"{draw(_num):>2} {draw(_hex):>8} Rx -  {draw(_num)}    {data}")
    if kind == ".csv":
        return ",".join([draw(_num), draw(_hex), draw(st.sampled_from("01x")), draw(st.sampled_from("01")),
                         draw(st.sampled_from("01")), draw(_num), draw(st.text("ABCabc0123+/=", max_size=100))])
    return f"({draw(_num)}) {draw(st.sampled_from(['can0', 'vcan9', '0', '99999999999', '']))} {draw(_hex)}#{data.replace(' ', '')}"


@st.composite
def mutated_text(draw, kind: str) -> bytes:
    lines = F.seed_text(kind).splitlines(keepends=True)
    for _ in range(draw(st.integers(1, 6))):
        op = draw(st.sampled_from(["replace", "insert", "delete", "junk", "truncate"]))
        i = draw(st.integers(0, max(len(lines) - 1, 0)))
        if op == "replace" and lines:
            lines[i] = draw(text_line(kind)) + "\n"
        elif op == "insert":
            lines.insert(i, draw(text_line(kind)) + "\n")
        elif op == "delete" and lines:
            del lines[i]
        elif op == "junk":
            lines.insert(i, draw(st.text(max_size=200)) + draw(st.sampled_from(["\n", "\r\n", ""])))
        elif op == "truncate" and lines:
            lines[i] = lines[i][: draw(st.integers(0, len(lines[i])))]
    return "".join(lines).encode("utf-8", errors="replace")


@pytest.mark.parametrize("kind", [".asc", ".trc", ".csv", ".log"])
def test_text_logs_exit_0_or_input_error(kind):
    @SETTINGS
    @given(mutated_text(kind))
    def prop(data):
        _bounded(kind, data)

    prop()


_SEED_BLF = None


def _seed_blf() -> bytes:
    global _SEED_BLF
    if _SEED_BLF is None:
        _SEED_BLF = F.seed_blf()
    return _SEED_BLF


def _object_offsets(b: bytes) -> list[int]:
    out, pos = [], struct.unpack_from("<I", b, 4)[0]
    while pos + 16 <= len(b) and b[pos:pos + 4] == b"LOBJ":
        out.append(pos)
        size = struct.unpack_from("<I", b, pos + 8)[0]
        pos += max(size, 16) + size % 4
    return out


@st.composite
def mutated_blf(draw) -> bytes:
    from rigpipe.io.can.blf_writer import blf_container, blf_fd64_object

    b = bytearray(_seed_blf())
    offs = _object_offsets(bytes(b))
    for _ in range(draw(st.integers(1, 5))):
        op = draw(st.sampled_from(["size", "declared", "method", "bytes", "truncate", "header", "append"]))
        o = draw(st.sampled_from(offs))
        if op in ("size", "declared", "method") and o + 28 > len(b):
            continue               # cut off by an earlier truncation
        if op == "size":           # the object size field (python-can trusts it)
            struct.pack_into("<I", b, o + 8, draw(st.one_of(st.integers(0, 64), st.integers(0, 2 ** 32 - 1))))
        elif op == "declared":     # the container's declared uncompressed size
            struct.pack_into("<I", b, o + 24, draw(st.integers(0, 2 ** 32 - 1)))
        elif op == "method":
            struct.pack_into("<H", b, o + 16, draw(st.integers(0, 3)))
        elif op == "bytes":
            at = draw(st.integers(0, len(b) - 1))
            chunk = draw(st.binary(min_size=1, max_size=16))
            b[at:at + len(chunk)] = chunk
        elif op == "truncate":
            del b[draw(st.integers(0, len(b))):]
        elif op == "header":
            struct.pack_into("<I", b, draw(st.sampled_from([4, 48, 52])), draw(st.integers(0, 2 ** 32 - 1)))
        else:                      # a CAN FD 64 object with arbitrary fields, in a stored container
            obj = blf_fd64_object(draw(st.integers(0, 2 ** 32 - 1)), draw(st.integers(0, 255)),
                                  draw(st.binary(max_size=80)), valid=draw(st.integers(0, 255)),
                                  channel=draw(st.integers(0, 255)), ts_ns=draw(st.integers(0, 2 ** 63)))
            b += blf_container(obj, method=draw(st.sampled_from([0, 2])))
        if len(b) < 16:
            break
    return bytes(b)


@SETTINGS
@given(mutated_blf(), st.booleans())
def test_blf_objects_exit_0_or_input_error(data, gz):
    import gzip

    _bounded(".blf", data)
    if gz:
        F.check_log(gzip.compress(data), ".blf.gz")


_sg_num = st.one_of(st.integers(-3, 600), st.integers(0, 2 ** 40), st.just(2 ** 31 - 1))
_factor = st.one_of(st.floats(allow_nan=False).map(repr), st.integers(-10 ** 25, 10 ** 25).map(str),
                    st.sampled_from(["1e308", "-1e308", "1e999", "0", "1"]))


@st.composite
def dbc_text(draw) -> str:
    lines = F.seed_text(".dbc").splitlines()
    sg = [i for i, ln in enumerate(lines) if ln.lstrip().startswith("SG_")]
    for _ in range(draw(st.integers(1, 4))):
        i = draw(st.sampled_from(sg))
        name = lines[i].split()[1]
        lines[i] = (f" SG_ {name} : {draw(_sg_num)}|{draw(_sg_num)}@{draw(st.sampled_from('01'))}"
                    f"{draw(st.sampled_from('+-'))} ({draw(_factor)},{draw(_factor)}) [0|1] \"\" LOGGER")
    if draw(st.booleans()):
        bo = [i for i, ln in enumerate(lines) if ln.startswith("BO_")]
        i = draw(st.sampled_from(bo))
        parts = lines[i].split()
        parts[3] = str(draw(st.one_of(st.integers(0, 70), st.integers(0, 2 ** 33))))
        lines[i] = " ".join(parts)
    for _ in range(draw(st.integers(0, 2))):
        i = draw(st.sampled_from(sg))
        msg_id = next(ln.split()[1] for ln in reversed(lines[:i]) if ln.startswith("BO_"))
        lines.append(f"SIG_VALTYPE_ {msg_id} {lines[i].split()[1]} : {draw(st.sampled_from('0123'))};")
    return "\n".join(lines) + "\n"


@SETTINGS
@given(dbc_text())
def test_dbc_text_exit_0_or_input_error(text):
    _bounded(".dbc", text.encode())


def test_regression_files():
    """The inputs the properties and the fuzzer found (and the issue's hand-made ones), replayed."""
    files = sorted(p for p in REG.iterdir() if p.suffix != ".md" and p.name != "expect.txt")
    assert files
    for p in files:
        kind = next(k for k in (".asc.gz", ".blf.gz", *F.KINDS) if p.name.endswith(k))
        out = F.check(kind, p.read_bytes()) if kind in F.KINDS else F.check_log(p.read_bytes(), kind)
        expect = (REG / "expect.txt").read_text().splitlines()
        want = next((ln.split(" ", 1)[1] for ln in expect if ln.split(" ", 1)[0] == p.name), None)
        if want is not None:
            assert want in out, (p.name, out)


_SEED_SPLIT = None


def _seed_split() -> bytes:
    """Mixed objects (v1/v2 headers, 1 ns/10 µs, classic/FD/FD64/error/marker) in containers cut mid-object."""
    global _SEED_SPLIT
    if _SEED_SPLIT is None:
        inner = F.mixed_inner(80, seed=11)
        _SEED_SPLIT = F.blf_file(inner, split=701)
    return _SEED_SPLIT


@SETTINGS
@given(st.integers(0, 10 ** 6), st.lists(st.tuples(st.integers(0, 10 ** 6), st.integers(0, 255)), max_size=6),
       st.integers(1, 64), st.booleans())
def test_vectorised_blf_parser_truncated_or_corrupted(cut, flips, batch, salvage):
    """The vectorised parser (BlfFrames, batches of 1..64 frames) on a cut and byte-flipped file:
    a one-line InputError naming the file, or batches of ≤ ``batch`` frames whose count is the
    report's; a damaged file read with salvage always says so in a warning with the byte."""
    import tempfile

    from rigpipe.errors import InputError
    from rigpipe.io.can.blf import BlfFrames

    b = bytearray(_seed_split())
    b = b[: 144 + cut % (len(b) - 143)]
    for at, v in flips:
        b[at % len(b)] = v
    with tempfile.TemporaryDirectory() as d:
        p = Path(d) / "f.blf"
        p.write_bytes(bytes(b))
        it = BlfFrames(p, salvage=salvage, batch_frames=batch)
        try:
            sizes = [len(x) for x in it]
        except InputError as exc:
            assert "\n" not in str(exc) and "f.blf" in str(exc)
            return
        assert all(0 < s <= batch for s in sizes) and sum(sizes) == it.report["frames"]
        blf = it.report["blf"]
        if blf["truncated"]:
            assert salvage and any(f"at byte {blf['at_byte']}" in w for w in it.report["warnings"])
