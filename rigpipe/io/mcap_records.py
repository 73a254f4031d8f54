"""Low-level MCAP record parsing (https://mcap.dev/spec), with the checks rigpipe needs.

Why not only the ``mcap`` package: rigpipe must name the chunk whose CRC fails,
refuse an absurd declared uncompressed size *before* allocating, count what was
recovered before a truncation, and walk millions of small messages faster than
one Python object per message. This module reads the file through ``mmap`` and
parses records with ``struct``; message payloads are handed on as offsets into
the (decompressed) chunk buffer, never copied one by one.

Everything here raises :class:`McapFormatError` (with the byte offset); the
reader turns it into a one-line ``InputError`` naming the file.
"""
from __future__ import annotations

import mmap
import struct
import zlib
from dataclasses import dataclass, field
from pathlib import Path


MAGIC = b"\x89MCAP0\r\n"

OP_HEADER, OP_FOOTER, OP_SCHEMA, OP_CHANNEL, OP_MESSAGE, OP_CHUNK = 1, 2, 3, 4, 5, 6
OP_MESSAGE_INDEX, OP_CHUNK_INDEX, OP_ATTACHMENT, OP_ATTACHMENT_INDEX = 7, 8, 9, 10
OP_STATISTICS, OP_METADATA, OP_METADATA_INDEX, OP_SUMMARY_OFFSET, OP_DATA_END = 11, 12, 13, 14, 15

#: Largest decompressed chunk rigpipe accepts (bytes).
MAX_CHUNK_BYTES = 1 << 31
#: Largest plausible compression ratio for a chunk of sensor data; a larger declared
#: uncompressed size is refused before allocating (when the chunk is also > 64 MiB).
MAX_COMPRESSION_RATIO = 1000
#: Work and memory bound per input byte: all compressed chunks of a file together may inflate to
#: at most ``max(MIN_INFLATE_BUDGET, MAX_FILE_INFLATE_RATIO * file size)`` bytes (checked on the
#: declared sizes, before decompressing). Sensor data compresses 1.1-5x; 100x keeps a file under
#: 1 MB below 100 MiB of decompressed data. Records are >= 31 bytes (a message with an empty
#: payload), so this also bounds the number of messages walked per input byte.
MAX_FILE_INFLATE_RATIO = 100
MIN_INFLATE_BUDGET = 16 << 20

_U8 = struct.Struct("<B")
_U16 = struct.Struct("<H")
_U32 = struct.Struct("<I")
_U64 = struct.Struct("<Q")
_REC = struct.Struct("<BQ")
_MSG = struct.Struct("<HIQQ")


class McapFormatError(Exception):
    """Damaged or invalid MCAP data; ``offset`` is the byte position in the file."""

    def __init__(self, msg: str, offset: int | None = None, kind: str = "invalid"):
        super().__init__(msg)
        self.offset = offset
        self.kind = kind  # invalid | truncated | crc | compression | size | budget


@dataclass
class Schema:
    id: int
    name: str
    encoding: str
    data: bytes


@dataclass
class Channel:
    id: int
    schema_id: int
    topic: str
    message_encoding: str
    metadata: dict[str, str]


@dataclass
class Attachment:
    log_time: int
    create_time: int
    name: str
    media_type: str
    data: bytes
    crc: int
    offset: int


@dataclass
class ChunkHeader:
    start_time: int
    end_time: int
    uncompressed_size: int
    uncompressed_crc: int
    compression: str
    records_offset: int   # absolute offset of the compressed records in the file
    records_length: int


@dataclass
class Footer:
    summary_start: int
    summary_offset_start: int
    summary_crc: int


@dataclass
class Statistics:
    message_count: int
    schema_count: int
    channel_count: int
    attachment_count: int
    metadata_count: int
    chunk_count: int
    message_start_time: int
    message_end_time: int
    channel_message_counts: dict[int, int]


@dataclass
class ChunkIndex:
    message_start_time: int
    message_end_time: int
    chunk_start_offset: int
    chunk_length: int
    message_index_offsets: dict[int, int]
    message_index_length: int
    compression: str
    compressed_size: int
    uncompressed_size: int


@dataclass
class AttachmentIndex:
    offset: int
    length: int
    log_time: int
    create_time: int
    data_size: int
    name: str
    media_type: str


@dataclass
class MetadataIndex:
    offset: int
    length: int
    name: str


# --------------------------------------------------------------------------- primitive readers
class _Cursor:
    """Bounded reads from a buffer; any overrun raises McapFormatError (truncated record)."""

    __slots__ = ("buf", "pos", "end", "base")

    def __init__(self, buf, pos: int, end: int, base: int = 0):
        self.buf, self.pos, self.end, self.base = buf, pos, end, base

    def _need(self, n: int) -> None:
        if self.pos + n > self.end:
            raise McapFormatError(f"record field runs past the end of its record at byte {self.base + self.pos}",
                                  self.base + self.pos)

    def u16(self) -> int:
        self._need(2)
        v = _U16.unpack_from(self.buf, self.pos)[0]
        self.pos += 2
        return v

    def u32(self) -> int:
        self._need(4)
        v = _U32.unpack_from(self.buf, self.pos)[0]
        self.pos += 4
        return v

    def u64(self) -> int:
        self._need(8)
        v = _U64.unpack_from(self.buf, self.pos)[0]
        self.pos += 8
        return v

    def raw(self, n: int) -> bytes:
        self._need(n)
        v = bytes(self.buf[self.pos:self.pos + n])
        self.pos += n
        return v

    def string(self) -> str:
        n = self.u32()
        b = self.raw(n)
        try:
            return b.decode("utf-8")
        except UnicodeDecodeError:
            raise McapFormatError(f"invalid UTF-8 string at byte {self.base + self.pos - n}",
                                  self.base + self.pos - n) from None

    def str_map(self) -> dict[str, str]:
        n = self.u32()
        end = self.pos + n
        if end > self.end:
            raise McapFormatError(f"map runs past the end of its record at byte {self.base + self.pos}",
                                  self.base + self.pos)
        out = {}
        while self.pos < end:
            k = self.string()
            out[k] = self.string()
        return out

    def u16_u64_map(self) -> dict[int, int]:
        n = self.u32()
        end = self.pos + n
        out = {}
        while self.pos < end:
            k = self.u16()
            out[k] = self.u64()
        return out


def parse_schema(buf, pos, end, base=0) -> Schema:
    c = _Cursor(buf, pos, end, base)
    sid = c.u16()
    name = c.string()
    enc = c.string()
    n = c.u32()
    return Schema(sid, name, enc, c.raw(n))


def parse_channel(buf, pos, end, base=0) -> Channel:
    c = _Cursor(buf, pos, end, base)
    cid = c.u16()
    sid = c.u16()
    topic = c.string()
    enc = c.string()
    return Channel(cid, sid, topic, enc, c.str_map())


def parse_attachment(buf, pos, end, base=0) -> Attachment:
    c = _Cursor(buf, pos, end, base)
    log_time = c.u64()
    create_time = c.u64()
    name = c.string()
    media = c.string()
    n = c.u64()
    data = c.raw(n)
    crc = c.u32()
    return Attachment(log_time, create_time, name, media, data, crc, base + pos)


def attachment_crc_ok(buf, pos, end, att: Attachment) -> bool:
    """CRC-32 of the attachment record (everything before the crc field), 0 = not stored."""
    if att.crc == 0:
        return True
    return zlib.crc32(buf[pos:end - 4]) == att.crc


def parse_metadata(buf, pos, end, base=0) -> tuple[str, dict[str, str]]:
    c = _Cursor(buf, pos, end, base)
    name = c.string()
    return name, c.str_map()


def parse_header(buf, pos, end, base=0) -> tuple[str, str]:
    c = _Cursor(buf, pos, end, base)
    profile = c.string()
    return profile, c.string()


def parse_footer(buf, pos, end, base=0) -> Footer:
    c = _Cursor(buf, pos, end, base)
    return Footer(c.u64(), c.u64(), c.u32())


def parse_statistics(buf, pos, end, base=0) -> Statistics:
    c = _Cursor(buf, pos, end, base)
    mc = c.u64()
    sc, cc = c.u16(), c.u32()
    ac, mdc, chc = c.u32(), c.u32(), c.u32()
    st, et = c.u64(), c.u64()
    return Statistics(mc, sc, cc, ac, mdc, chc, st, et, c.u16_u64_map())


def parse_chunk_index(buf, pos, end, base=0) -> ChunkIndex:
    c = _Cursor(buf, pos, end, base)
    st, et = c.u64(), c.u64()
    off, ln = c.u64(), c.u64()
    mio = c.u16_u64_map()
    mil = c.u64()
    comp = c.string()
    return ChunkIndex(st, et, off, ln, mio, mil, comp, c.u64(), c.u64())


def parse_attachment_index(buf, pos, end, base=0) -> AttachmentIndex:
    c = _Cursor(buf, pos, end, base)
    off, ln, lt, ct, ds = c.u64(), c.u64(), c.u64(), c.u64(), c.u64()
    name = c.string()
    return AttachmentIndex(off, ln, lt, ct, ds, name, c.string())


def parse_metadata_index(buf, pos, end, base=0) -> MetadataIndex:
    c = _Cursor(buf, pos, end, base)
    off, ln = c.u64(), c.u64()
    return MetadataIndex(off, ln, c.string())


def parse_message_index_count(buf, pos, end) -> tuple[int, int]:
    """(channel_id, number of entries) of a MessageIndex record."""
    c = _Cursor(buf, pos, end)
    cid = c.u16()
    n = c.u32()
    return cid, n // 16


def parse_chunk_header(buf, pos, end, base=0) -> ChunkHeader:
    c = _Cursor(buf, pos, end, base)
    st, et = c.u64(), c.u64()
    usize = c.u64()
    crc = c.u32()
    comp = c.string()
    rlen = c.u64()
    if c.pos + rlen > end:
        raise McapFormatError(f"chunk records ({rlen} bytes) run past the chunk at byte {base + c.pos}",
                              base + c.pos, "truncated")
    return ChunkHeader(st, et, usize, crc, comp, base + c.pos, rlen)


# --------------------------------------------------------------------------- the file
class McapFile:
    """An MCAP file opened read-only through mmap."""

    def __init__(self, path: str | Path):
        self.path = Path(path)
        self.size = self.path.stat().st_size
        self._f = open(self.path, "rb")
        self.inflate_budget = max(MIN_INFLATE_BUDGET, MAX_FILE_INFLATE_RATIO * self.size)
        self.inflated = 0   # declared bytes of the compressed chunks decompressed so far
        if self.size == 0:
            self.buf = b""
        else:
            self.buf = mmap.mmap(self._f.fileno(), 0, access=mmap.ACCESS_READ)
        self.released = 0   # bytes [0, released) were handed back (release)

    #: bytes read between two releases of the mapped pages
    RELEASE_BYTES = 64 << 20

    def release(self, upto: int) -> None:
        """Drop the mapped pages of bytes ``[0, upto)`` from this process's resident memory once
        :attr:`RELEASE_BYTES` were read past the last release (``madvise(MADV_DONTNEED)`` on a
        read-only file mapping: the pages stay in the page cache, and a later access reads them
        again, so views into them stay valid). Without it a streamed walk's RSS grows by the
        file's size."""
        if not isinstance(self.buf, mmap.mmap) or not hasattr(mmap, "MADV_DONTNEED"):
            return
        end = (min(upto, self.size) // mmap.PAGESIZE) * mmap.PAGESIZE
        if end - self.released < self.RELEASE_BYTES:
            return
        try:
            self.buf.madvise(mmap.MADV_DONTNEED, self.released, end - self.released)
        except (OSError, ValueError):     # an advice, not a requirement
            return
        self.released = end

    def crc32(self, end: int) -> int:
        """CRC-32 of bytes ``[0, end)``, piece by piece, releasing the pages read (:meth:`release`)."""
        crc, step = 0, self.RELEASE_BYTES
        view = memoryview(self.buf)
        for lo in range(0, end, step):
            crc = zlib.crc32(view[lo:min(end, lo + step)], crc)
            self.released = min(self.released, lo)
            self.release(min(end, lo + step))
        del view
        return crc

    def close(self) -> None:
        if isinstance(self.buf, mmap.mmap):
            try:
                self.buf.close()
            except BufferError:
                pass  # views still referenced (e.g. by an exception being raised); freed with them
        self._f.close()

    def __enter__(self):
        return self

    def __exit__(self, *a):
        self.close()

    # ---------------------------------------------------------------- structure
    def check_magic(self) -> None:
        if self.size == 0:
            raise McapFormatError("empty file (0 bytes), not an MCAP recording", 0, "empty")
        if self.size < len(MAGIC) or self.buf[:8] != MAGIC:
            raise McapFormatError("not an MCAP file (bad magic bytes)", 0, "magic")

    def has_end_magic(self) -> bool:
        return self.size >= 16 and self.buf[self.size - 8:self.size] == MAGIC

    def footer(self) -> Footer | None:
        """The footer, or None if the file does not end with footer + magic."""
        if not self.has_end_magic() or self.size < 8 + 9 + 20 + 8:
            return None
        p = self.size - 8 - 29
        op, ln = _REC.unpack_from(self.buf, p)
        if op != OP_FOOTER or ln != 20:
            return None
        return parse_footer(self.buf, p + 9, p + 29, 0)

    def iter_records(self, start: int = 8, end: int | None = None):
        """Yield ``(opcode, body_start, body_end)`` of top-level records from ``start``.

        Stops after the footer. Raises McapFormatError(kind="truncated") when a record
        header or body runs past ``end`` (default: the file size).
        """
        buf = self.buf
        end = self.size if end is None else end
        pos = start
        while True:
            if pos + 9 > end:
                if pos == end and end != self.size:
                    return
                raise McapFormatError(f"truncated at byte {pos} (record header cut off)", pos, "truncated")
            op, ln = _REC.unpack_from(buf, pos)
            body = pos + 9
            if body + ln > end:
                if end == self.size and self.footer() is not None:
                    # the file ends properly: a length field is damaged, the file is not cut short
                    raise McapFormatError(f"damaged record at byte {pos} (opcode {op} declares {ln} bytes, past "
                                          f"the end of the file at {end}; the file has its footer)", pos, "truncated")
                raise McapFormatError(f"truncated at byte {pos} (record of {ln} bytes, opcode {op}, "
                                      f"runs past the end of the file at {end})", pos, "truncated")
            yield op, body, body + ln
            pos = body + ln
            if op == OP_FOOTER:
                return

    def chunk_data(self, hdr: ChunkHeader, chunk_no: int, chunk_offset: int,
                   max_bytes: int = MAX_CHUNK_BYTES) -> bytes | memoryview:
        """Decompress and CRC-check one chunk. Checks the declared size before allocating."""
        where = f"chunk {chunk_no} at byte {chunk_offset}"
        comp = hdr.compression
        usize = hdr.uncompressed_size
        clen = hdr.records_length
        if usize > max_bytes or (comp and usize > (64 << 20) and usize > MAX_COMPRESSION_RATIO * max(clen, 1)):
            raise McapFormatError(f"{where}: declared uncompressed size {usize} bytes is absurd for "
                                  f"{clen} compressed bytes; refused before allocating", chunk_offset, "size")
        if comp:
            if self.inflated + usize > self.inflate_budget:
                raise McapFormatError(
                    f"{where}: the compressed chunks would inflate to more than {self.inflate_budget} bytes "
                    f"({self.inflated} so far + {usize} declared; the limit is max({MIN_INFLATE_BUDGET >> 20} MiB, "
                    f"{MAX_FILE_INFLATE_RATIO}x the file's {self.size} bytes)): a decompression bomb, refused "
                    "before decompressing", chunk_offset, "budget")
            self.inflated += usize
        src = memoryview(self.buf)[hdr.records_offset:hdr.records_offset + clen]
        if comp == "":
            if usize != clen:
                raise McapFormatError(f"{where}: uncompressed chunk declares {usize} bytes but holds {clen}",
                                      chunk_offset, "size")
            data = src
        else:
            data = decompress_bounded(comp, src, usize, where, chunk_offset)
        if hdr.uncompressed_crc != 0:
            crc = zlib.crc32(data)
            if crc != hdr.uncompressed_crc:
                raise McapFormatError(f"{where}: CRC mismatch (stored {hdr.uncompressed_crc:#010x}, "
                                      f"computed {crc:#010x})", chunk_offset, "crc")
        return data


def decompress_bounded(comp: str, src, usize: int, where: str, offset: int) -> bytearray:
    """Decompress ``src`` to exactly ``usize`` bytes, never producing more than ``usize + 1``.

    The frame header's content size (when the frame stores one) is compared with the
    declared size first, so a lying header costs nothing; otherwise the frame is
    decompressed by streaming into a buffer of ``usize + 1`` bytes and stops there: a frame
    that inflates past the declared size is refused after at most ``usize + 1`` bytes
    (zstandard ``stream_reader.readinto``, lz4 ``LZ4FrameDecompressor.decompress(max_length=)``).
    """
    def fail(what: str, kind: str = "compression") -> McapFormatError:
        return McapFormatError(f"{where}: {what}", offset, kind)

    if comp == "zstd":
        import zstandard

        try:
            fcs = zstandard.frame_content_size(src)
        except zstandard.ZstdError as exc:
            raise fail(f"zstd decompression failed (bad frame header: {exc})") from None
        if fcs >= 0 and fcs != usize:
            raise fail(f"zstd frame declares {fcs} bytes, the chunk declares {usize}; refused before decompressing")
        out = bytearray(usize + 1)
        n = 0
        try:
            with zstandard.ZstdDecompressor().stream_reader(src, read_across_frames=True) as rd:
                mv = memoryview(out)
                while n <= usize:
                    k = rd.readinto(mv[n:])
                    if not k:
                        break
                    n += k
                mv.release()
        except zstandard.ZstdError as exc:
            raise fail(f"zstd decompression failed ({exc})") from None
    elif comp == "lz4":
        import lz4.frame

        try:
            info = lz4.frame.get_frame_info(src)
        except (RuntimeError, ValueError) as exc:
            raise fail(f"lz4 decompression failed ({exc})") from None
        fcs = int(info.get("content_size") or 0)
        if fcs and fcs != usize:
            raise fail(f"lz4 frame declares {fcs} bytes, the chunk declares {usize}; refused before decompressing")
        dec = lz4.frame.LZ4FrameDecompressor()
        try:
            res = dec.decompress(src, max_length=usize + 1)
        except (RuntimeError, ValueError) as exc:
            raise fail(f"lz4 decompression failed ({exc})") from None
        out = bytearray(res)
        del res
        n = len(out)
        if n == usize and not dec.eof:
            if dec.needs_input:
                raise fail(f"lz4 frame is cut short after {n} bytes")
            n = usize + 1                      # more output pending: the frame is larger than declared
    else:
        raise fail(f"unknown compression {comp!r}")
    if n > usize:
        raise fail(f"decompresses to more than the declared {usize} bytes; stopped at {usize + 1}", "size")
    if n != usize:
        raise fail(f"decompressed to {n} bytes, declared {usize}")
    del out[usize:]
    return out


@dataclass
class MessageRefs:
    """Messages of one buffer, as parallel arrays (payload = buf[offset:offset+length])."""

    channel_id: list = field(default_factory=list)
    sequence: list = field(default_factory=list)
    log_time: list = field(default_factory=list)
    publish_time: list = field(default_factory=list)
    offset: list = field(default_factory=list)
    length: list = field(default_factory=list)

    def __len__(self) -> int:
        return len(self.offset)


def walk_chunk(data, base_offset: int, chunk_no: int, on_schema, on_channel) -> MessageRefs:
    """Walk the records inside a decompressed chunk; messages are returned as offsets.

    ``on_schema(Schema)`` / ``on_channel(Channel)`` are called for records found inside.
    """
    refs = MessageRefs()
    ch_ids, seqs, lts, pts, offs, lens = (refs.channel_id, refs.sequence, refs.log_time, refs.publish_time,
                                          refs.offset, refs.length)
    unpack_rec, unpack_msg = _REC.unpack_from, _MSG.unpack_from
    n = len(data)
    pos = 0
    while pos < n:
        if pos + 9 > n:
            raise McapFormatError(f"chunk {chunk_no}: record header cut off at chunk byte {pos}", base_offset,
                                  "invalid")
        op, ln = unpack_rec(data, pos)
        body = pos + 9
        nxt = body + ln
        if nxt > n:
            raise McapFormatError(f"chunk {chunk_no}: record at chunk byte {pos} runs past the chunk",
                                  base_offset, "invalid")
        if op == OP_MESSAGE:
            if ln < 22:
                raise McapFormatError(f"chunk {chunk_no}: message record too short at chunk byte {pos}",
                                      base_offset, "invalid")
            cid, sq, lt, pt = unpack_msg(data, body)
            ch_ids.append(cid)
            seqs.append(sq)
            lts.append(lt)
            pts.append(pt)
            offs.append(body + 22)
            lens.append(ln - 22)
        elif op == OP_SCHEMA:
            on_schema(parse_schema(data, body, nxt))
        elif op == OP_CHANNEL:
            on_channel(parse_channel(data, body, nxt))
        pos = nxt
    return refs
