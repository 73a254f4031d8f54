"""MCAP reader: rig recordings in MCAP, decoded in batches by the decoder registry.

``McapReader(path).iter_blocks(rig)`` walks the file once (through mmap), checks every
CRC (chunks, data section, attachments), decompresses chunks after checking the
declared size, and hands each chunk's messages, per channel, to the decoder
registered for the channel's (schema encoding, schema name)
(:mod:`rigpipe.io.decoders`). Every :data:`_DRAIN_BYTES` of payload the decoders are drained:
their RawChannel fragments are handed on in file order, so memory is bounded by a few chunks,
not the recording (decoders that cannot stream, the CAN-frame ones, hand everything on at the
end). ``read(rig)`` assembles the fragments into whole channels. Topics no sensor maps are
counted and reported.

Damaged input gives one-line :class:`~rigpipe.errors.InputError`\\ s:

- not an MCAP / empty file / no messages;
- truncated: how many messages were recovered before the break (kept with ``salvage``);
- a chunk with a CRC mismatch, a failed LZ4/zstd decompression or an absurd declared
  size: named by number and byte offset (skipped with ``salvage``);
- a mapped topic with an unknown schema encoding (unmapped: a warning);
- rig sensors whose topics are not in the file, and CAN-signal sensors when the file
  has no CAN topic (``can_msgs/msg/Frame`` or ``rigpipe.CanFrameBlock``); with ``salvage``
  on a truncated file, warnings instead.

``mcap_info(path)`` summarises a file from its summary section without decoding
messages (falling back to a record scan when the summary is incomplete).
"""
from __future__ import annotations

import struct
import zlib
from collections import defaultdict
from pathlib import Path
from typing import Callable, Iterator

import numpy as np

from rigpipe.errors import InputError
from rigpipe.io import mcap_records as R
from rigpipe.io.base import RawChannel, ReadResult, Reader, assemble_channels, check_input_file, register_reader
from rigpipe.io.decoders import ChannelInfo, MessageBatch, find_decoder

RIG_ATTACHMENT = "rig.toml"
CAN_FRAME_SCHEMAS = ("can_msgs/msg/Frame", "rigpipe.CanFrameBlock")   # what CAN in MCAP is (rigpipe.io.can.mcap_frames)
_FLUSH_MESSAGES = 1 << 16
#: Payload bytes fed to the decoders between two drains (fragments handed on).
_DRAIN_BYTES = 4 << 20
_INT64_MAX = np.uint64(2**63 - 1)


def _err(path: Path, exc: R.McapFormatError) -> InputError:
    return InputError(f"{path}: {exc}")


@register_reader(".mcap")
class McapReader(Reader):
    """Reader for ``.mcap`` rig recordings (see the module docstring)."""

    def _open(self) -> R.McapFile:
        try:
            mf = R.McapFile(self.path)
        except OSError as exc:
            raise InputError(f"{self.path}: cannot open ({exc.strerror})") from None
        try:
            mf.check_magic()
        except R.McapFormatError as exc:
            mf.close()
            raise _err(self.path, exc) from None
        return mf

    # ---------------------------------------------------------------- attachments
    def attachments(self) -> list[R.Attachment]:
        """All attachments (a walk over the top-level records; chunk contents are skipped, not decompressed)."""
        with self._open() as mf:
            out = []
            try:
                for op, a, b in mf.iter_records():
                    if op == R.OP_ATTACHMENT:
                        att = R.parse_attachment(mf.buf, a, b, 0)
                        if not R.attachment_crc_ok(mf.buf, a, b, att):
                            raise InputError(f"{self.path}: attachment {att.name!r} at byte {a - 9}: CRC mismatch")
                        out.append(att)
            except R.McapFormatError:
                pass  # truncated files: the attachments before the break
            return out

    def rig_toml_lookup(self) -> str:
        return f"no {RIG_ATTACHMENT} attachment"

    def read_rig_toml(self) -> str | None:
        for att in self.attachments():
            if att.name == RIG_ATTACHMENT:
                try:
                    return att.data.decode("utf-8")
                except UnicodeDecodeError:
                    raise InputError(f"{self.path}: attachment rig.toml is not UTF-8 text") from None
        return None

    # ---------------------------------------------------------------- decoding
    def read(self, rig, *, salvage: bool = False, progress: Callable[[int, int], None] | None = None) -> ReadResult:
        frags = list(self.iter_blocks(rig, salvage=salvage, progress=progress))
        res = self.read_info
        res.channels = assemble_channels(frags, self._order)
        return res

    def iter_blocks(self, rig, *, salvage: bool = False,
                    progress: Callable[[int, int], None] | None = None) -> Iterator[RawChannel]:
        self.read_info = None
        mf = self._open()
        try:
            dec = _Decode(self.path, mf, rig, salvage, progress)
            yield from dec.run()
            self.read_info, self._order = dec.info, dec.order
        finally:
            mf.close()


class _Decode:
    def __init__(self, path: Path, mf: R.McapFile, rig, salvage: bool, progress):
        self.path, self.mf, self.rig, self.salvage, self.progress = path, mf, rig, salvage, progress
        self.schemas: dict[int, R.Schema] = {}
        self.channels: dict[int, R.Channel] = {}
        self.decoders: dict[int, object] = {}
        self.skipped: dict[int, int] = defaultdict(int)   # channel id -> messages not decoded
        self.msg_index: dict[int, int] = defaultdict(int)
        self.warnings: list[str] = []
        self.n_messages = 0
        self.n_chunks = 0
        self.chunks_skipped: list[str] = []
        self.compression: dict[str, int] = defaultdict(int)
        self.by_topic: dict[str, list] = defaultdict(list)
        for s in rig.sensors:
            if s.source.topic is not None:
                self.by_topic[s.source.topic].append(s)
        self.can_sensors = [s for s in rig.sensors if s.source.is_can]
        self.rig_toml_crc_checked = False
        self.bad_times = 0            # messages dropped (salvage) for a time >= 2**63 ns
        self.bad_time_first = ""
        self.fed_bytes = 0            # payload bytes fed since the last drain
        self.samples: dict[str, int] = defaultdict(int)   # sensor -> samples handed on
        self.order: list[str] = []    # the sensors' channels in decoder order (as ``finish`` lists them)
        self.info: ReadResult | None = None

    # -------------------------------------------------------------- records
    def on_schema(self, s: R.Schema) -> None:
        self.schemas[s.id] = s

    def on_channel(self, c: R.Channel) -> None:
        if c.id in self.channels:
            return
        self.channels[c.id] = c
        sch = self.schemas.get(c.schema_id) if c.schema_id else None
        if c.schema_id and sch is None:
            raise InputError(f"{self.path}: channel {c.id} ({c.topic}) refers to schema {c.schema_id}, "
                             "which is not defined before it")
        s_enc = sch.encoding if sch else ""
        s_name = sch.name if sch else ""
        cls = find_decoder(s_enc, s_name)
        sensors = self.by_topic.get(c.topic, [])
        info = ChannelInfo(c.id, c.topic, c.message_encoding, c.metadata, s_name, s_enc, sch.data if sch else b"")
        if cls is not None and getattr(cls, "wants_all", False):
            if sensors or self.can_sensors:
                self.decoders[c.id] = cls(info, sensors or self.can_sensors, self.rig, str(self.path))
            return
        if sensors:
            if cls is None:
                names = ", ".join(s.name for s in sensors)
                raise InputError(f"{self.path}: topic {c.topic} (sensor {names}): no decoder for schema encoding "
                                 f"{s_enc or '(none)'!r}, schema {s_name or '(none)'!r}, message encoding "
                                 f"{c.message_encoding!r}")
            self.decoders[c.id] = cls(info, sensors, self.rig, str(self.path))
        elif cls is None:
            self.warnings.append(f"topic {c.topic}: unknown schema encoding {s_enc or '(none)'!r} "
                                 f"(schema {s_name or '(none)'!r}); not mapped by the rig, skipped")

    def feed(self, buf, refs: R.MessageRefs) -> None:
        n = len(refs)
        if not n:
            return
        cid = np.asarray(refs.channel_id, np.int64)
        offs = np.asarray(refs.offset, np.int64)
        lens = np.asarray(refs.length, np.int64)
        # MCAP times are uint64; rigpipe's are int64 ns (up to year 2262): convert without overflow
        lt = np.asarray(refs.log_time, np.uint64)
        pt = np.asarray(refs.publish_time, np.uint64)
        sq = np.asarray(refs.sequence, np.int64)
        bad_time = (lt > _INT64_MAX) | (pt > _INT64_MAX)
        uniq = np.unique(cid)
        for c in uniq.tolist():
            idx = np.flatnonzero(cid == c) if uniq.size > 1 else slice(None)   # one channel: views, no copy
            cnt = n if uniq.size == 1 else int(idx.size)
            if c not in self.channels:
                raise InputError(f"{self.path}: message on channel {c}, which is not defined before it")
            dec = self.decoders.get(c)
            if dec is None:
                self.skipped[c] += cnt
            else:
                idx = self._check_times(c, idx, lt, pt, bad_time)
                if isinstance(idx, slice) or idx.size:
                    self.fed_bytes += int(lens[idx].sum())
                    dec.feed(MessageBatch(buf, offs[idx], lens[idx], lt[idx].astype(np.int64),
                                          pt[idx].astype(np.int64), sq[idx], self.msg_index[c]))
            self.msg_index[c] += cnt
        self.n_messages += n

    def _check_times(self, c: int, idx: np.ndarray, lt, pt, bad_time) -> np.ndarray:
        """Messages of a decoded channel whose log/publish time is >= 2**63 ns: an input error
        (naming the topic and the message), or dropped and counted under ``salvage``."""
        bad = bad_time[idx]
        if not bad.any():
            return idx
        if isinstance(idx, slice):
            idx = np.arange(bad_time.size)
        k = int(np.flatnonzero(bad)[0])
        i = int(idx[k])
        field, v = ("log", int(lt[i])) if lt[i] > _INT64_MAX else ("publish", int(pt[i]))
        what = (f"topic {self.channels[c].topic}: message {self.msg_index[c] + k}: {field} time {v} ns is past "
                f"2**63-1 ns (year 2262), beyond rigpipe's int64 ns times")
        if not self.salvage:
            raise InputError(f"{self.path}: {what}")
        nb = int(bad.sum())
        self.bad_times += nb
        self.bad_time_first = self.bad_time_first or what
        return idx[~bad]

    def _progress(self, done: int) -> None:
        if self.progress is not None:
            self.progress(done, self.mf.size)

    # -------------------------------------------------------------- main loop
    def _drain(self, force: bool = False) -> Iterator[RawChannel]:
        """The decoders' fragments, once :data:`_DRAIN_BYTES` were fed since the last drain."""
        if not force and self.fed_bytes < _DRAIN_BYTES:
            return
        self.fed_bytes = 0
        for dec in self.decoders.values():
            for rc in dec.drain():
                self.samples[rc.name] += int(rc.time_ns.size)
                yield rc

    def run(self) -> Iterator[RawChannel]:
        """Walk the file, yielding fragments; ``self.info`` is the ReadResult (channels empty) at the end."""
        mf, path = self.mf, self.path
        buf = mf.buf
        top = R.MessageRefs()
        truncated = None
        data_end_crc = None
        data_end_pos = None
        footer_seen = False
        unpack_msg = R._MSG.unpack_from
        try:
            for op, a, b in mf.iter_records():
                if op == R.OP_MESSAGE:
                    if b - a < 22:
                        raise R.McapFormatError(f"message record too short at byte {a - 9}", a - 9)
                    c, sq, lt, pt = unpack_msg(buf, a)
                    top.channel_id.append(c)
                    top.sequence.append(sq)
                    top.log_time.append(lt)
                    top.publish_time.append(pt)
                    top.offset.append(a + 22)
                    top.length.append(b - a - 22)
                    if len(top) >= _FLUSH_MESSAGES:
                        self.feed(buf, top)
                        top = R.MessageRefs()
                        self._progress(b)
                        yield from self._drain()
                        mf.release(b)
                    continue
                if len(top):
                    self.feed(buf, top)
                    top = R.MessageRefs()
                    yield from self._drain()
                if op == R.OP_CHUNK:
                    self._chunk(a, b)
                    yield from self._drain()
                    mf.release(a - 9)           # the pages of what was read before this chunk
                elif op == R.OP_SCHEMA:
                    self.on_schema(R.parse_schema(buf, a, b, 0))
                elif op == R.OP_CHANNEL:
                    self.on_channel(R.parse_channel(buf, a, b, 0))
                elif op == R.OP_ATTACHMENT:
                    att = R.parse_attachment(buf, a, b, 0)
                    if not R.attachment_crc_ok(buf, a, b, att):
                        self._damaged(f"attachment {att.name!r} at byte {a - 9}: CRC mismatch")
                elif op == R.OP_DATA_END:
                    data_end_crc = R._U32.unpack_from(buf, a)[0] if b - a >= 4 else 0
                    data_end_pos = a - 9
                elif op == R.OP_FOOTER:
                    footer_seen = True
            if len(top):
                self.feed(buf, top)
            if not footer_seen or not mf.has_end_magic():
                truncated = f"truncated at byte {mf.size} (no footer)"
        except R.McapFormatError as exc:
            if exc.kind != "truncated":
                raise _err(path, exc) from None
            if len(top):
                self.feed(buf, top)
            truncated = str(exc)
        if truncated is not None:
            msg = f"{truncated}; {self.n_messages} messages recovered before the break"
            if not self.salvage:
                raise InputError(f"{path}: {msg}; rerun with --salvage to keep them")
            self.warnings.append(f"file is {msg} (salvaged)")
        elif data_end_crc:
            crc = mf.crc32(data_end_pos)
            if crc != data_end_crc:
                self._damaged(f"data section CRC mismatch (stored {data_end_crc:#010x}, computed {crc:#010x})")
        self._progress(mf.size)
        yield from self._drain(force=True)
        for dec in self.decoders.values():
            for rc in dec.finish():
                if rc.name not in self.order:
                    self.order.append(rc.name)
                self.samples[rc.name] += int(rc.time_ns.size)
                if rc.time_ns.size:
                    yield rc
            self.warnings.extend(dec.warnings)
        self.order += [n for n in self.samples if n not in self.order]
        self.info = self._result(truncated)

    def _damaged(self, what: str) -> None:
        if not self.salvage:
            raise InputError(f"{self.path}: {what}")
        self.warnings.append(f"{what} (salvage: ignored)")

    def _chunk(self, a: int, b: int) -> None:
        mf = self.mf
        k = self.n_chunks
        self.n_chunks += 1
        hdr = R.parse_chunk_header(mf.buf, a, b, 0)
        self.compression[hdr.compression or "none"] += 1
        try:
            data = mf.chunk_data(hdr, k, a - 9)
            refs = R.walk_chunk(data, a - 9, k, self.on_schema, self.on_channel)
        except R.McapFormatError as exc:
            if not self.salvage or exc.kind == "budget":
                raise _err(self.path, exc) from None
            self.chunks_skipped.append(str(exc))
            self.warnings.append(f"{exc} (salvage: chunk skipped)")
            return
        self.feed(data, refs)
        self._progress(b)

    def _salvage_summary(self, channels, truncated) -> None:
        """Under ``salvage``: one warning with the counts when anything was lost; an input error
        when nothing at all was recovered for the rig's sensors (an empty store is not a result)."""
        n_bad = len(self.chunks_skipped)
        n_ok = self.n_chunks - n_bad
        n_decoded = sum(int(self.msg_index[c]) for c in self.decoders)
        lost = n_bad or truncated is not None or self.bad_times
        counts = (f"{n_ok} of {self.n_chunks} chunks read, {n_bad} skipped; {self.n_messages} messages read, "
                  f"{n_decoded} on the rig's topics; {len(channels)} of {len(self.rig.sensors)} sensors with data")
        if not channels:
            first = (self.chunks_skipped[0] if self.chunks_skipped else truncated or self.bad_time_first
                     or "no messages on the rig's topics")
            raise InputError(f"{self.path}: --salvage recovered nothing ({counts}; first problem: {first})")
        if lost:
            self.warnings.append(f"salvage: {counts}")

    def _result(self, truncated) -> ReadResult:
        """The checks once every fragment is out, and the ReadResult without channels."""
        topics_in_file = {c.topic for c in self.channels.values()}
        if self.n_messages == 0 and not self.chunks_skipped:
            raise InputError(f"{self.path}: empty recording (no messages)")
        missing = [f"sensor {s.name}: topic {s.source.topic}"
                   for t, ss in self.by_topic.items() if t not in topics_in_file for s in ss]
        if self.can_sensors and not any(getattr(d, "wants_all", False) for d in self.decoders.values()):
            # CAN sensors map MESSAGE.SIGNAL, not a topic: what is missing is any CAN topic at all
            missing += [f"sensor {s.name}: a CAN topic ({' or '.join(CAN_FRAME_SCHEMAS)}) for CAN signal "
                        f"{s.source.can_signal}" for s in self.can_sensors]
        if missing:
            avail = ", ".join(sorted(topics_in_file)) or "none"
            msg = f"rig refers to topics not in the recording ({'; '.join(missing)}); topics present: {avail}"
            if not self.salvage or truncated is None:
                raise InputError(f"{self.path}: {msg}")
            self.warnings.append(msg)
        empty = [n for n in self.order if self.samples[n] == 0]
        if empty:
            if not self.salvage:
                raise InputError(f"{self.path}: no messages for sensor(s) {', '.join(empty)}")
            self.warnings.append(f"no messages recovered for sensor(s) {', '.join(empty)}; left out of the store")
        channels = [n for n in self.order if self.samples[n]]
        if self.bad_times:
            self.warnings.append(f"{self.bad_times} messages dropped for a time past 2**63-1 ns (first: "
                                 f"{self.bad_time_first}) (salvage)")
        if self.salvage:
            self._salvage_summary(channels, truncated)
        unknown: dict[str, int] = {}
        for cid, n in self.skipped.items():
            t = self.channels[cid].topic
            unknown[t] = unknown.get(t, 0) + n
        for t, n in sorted(unknown.items()):
            self.warnings.append(f"topic {t}: not mapped by the rig, {n} messages skipped")
        stats = {
            "format": "mcap", "messages": self.n_messages, "chunks": self.n_chunks,
            "compression": dict(self.compression), "truncated": truncated,
            "chunks_skipped": self.chunks_skipped,
            "messages_decoded": {self.channels[c].topic: int(self.msg_index[c]) for c in self.decoders},
        }
        return ReadResult(channels=[], rig_toml=None, warnings=self.warnings, unknown=unknown, stats=stats)


# --------------------------------------------------------------------------- info
def mcap_info(path: str | Path) -> dict:
    """What is in an MCAP file, from its summary section, without decoding messages.

    Returns a JSON-able dict: ``library``, ``profile``, ``schemas``, ``channels``
    (with ``message_count``), ``message_count``, ``time_span_ns``, ``attachments``,
    ``metadata``, ``chunks``, and ``source``: ``"summary"`` when the summary section
    answered everything, ``"scan"`` when records had to be walked (files written
    without statistics or indexes). Message payloads are never decoded.
    """
    path = check_input_file(path, "an MCAP file")
    rd = McapReader(path)
    mf = rd._open()
    try:
        return _info(path, mf)
    except R.McapFormatError as exc:
        raise _err(path, exc) from None
    finally:
        mf.close()


def _header(mf: R.McapFile) -> tuple[str, str]:
    for op, a, b in mf.iter_records(8):
        if op == R.OP_HEADER:
            return R.parse_header(mf.buf, a, b, 0)
        break
    return "", ""


def _info(path: Path, mf: R.McapFile) -> dict:
    buf = mf.buf
    profile, library = _header(mf)
    footer = mf.footer()
    schemas: dict[int, R.Schema] = {}
    channels: dict[int, R.Channel] = {}
    stats = None
    chunk_idx: list[R.ChunkIndex] = []
    att_idx: list[R.AttachmentIndex] = []
    md_idx: list[R.MetadataIndex] = []
    has_summary = footer is not None and footer.summary_start != 0
    warnings: list[str] = []
    if has_summary and footer.summary_crc != 0:
        # CRC-32 from the summary start through the footer's summary_offset_start field
        crc = zlib.crc32(memoryview(buf)[footer.summary_start:mf.size - 8 - 4])
        if crc != footer.summary_crc:
            warnings.append(f"summary section CRC mismatch (stored {footer.summary_crc:#010x}, computed {crc:#010x}); "
                            "records scanned instead")
            has_summary = False
    if has_summary:
        lo, hi = 8, mf.size - 8 - 29
        end = footer.summary_offset_start or hi
        if not lo <= footer.summary_start <= end <= hi:
            warnings.append(f"footer points outside the file (summary at {footer.summary_start}, offsets at "
                            f"{footer.summary_offset_start}, file {mf.size} bytes); records scanned instead")
            has_summary = False
    complete, counts, attachments, metadata, span, n_chunks, comp = False, {}, [], [], None, 0, {}
    if has_summary:
        try:
            stats = _read_summary(mf, footer.summary_start, end, schemas, channels, chunk_idx, att_idx, md_idx)
            complete, counts, attachments, metadata, span, n_chunks, comp = _from_summary(
                mf, stats, schemas, channels, chunk_idx, att_idx, md_idx)
        except (R.McapFormatError, struct.error, ValueError) as exc:
            warnings.append(f"summary section unreadable ({exc}); records scanned instead")
            schemas.clear(), channels.clear()
            complete = False
    if complete:
        source = "summary"
    else:
        schemas, channels, counts, attachments, metadata, span, n_chunks, comp = _scan(path, mf)
        source = "scan"
    return {
        "path": str(path), "size_bytes": mf.size, "profile": profile, "library": library, "source": source,
        "schemas": [{"id": s.id, "name": s.name, "encoding": s.encoding, "size_bytes": len(s.data)}
                    for s in sorted(schemas.values(), key=lambda s: s.id)],
        "channels": [{"id": c.id, "topic": c.topic, "message_encoding": c.message_encoding,
                      "schema_id": c.schema_id,
                      "schema_name": schemas[c.schema_id].name if c.schema_id in schemas else "",
                      "schema_encoding": schemas[c.schema_id].encoding if c.schema_id in schemas else "",
                      "metadata": dict(c.metadata), "message_count": int(counts.get(c.id, 0))}
                     for c in sorted(channels.values(), key=lambda c: c.id)],
        "message_count": int(sum(counts.values())),
        "time_span_ns": None if span is None else [int(span[0]), int(span[1])],
        "attachments": attachments,
        "metadata": metadata,
        "chunks": {"count": int(n_chunks), "compression": dict(comp)},
        "warnings": warnings,
    }


def _read_summary(mf, start, end, schemas, channels, chunk_idx, att_idx, md_idx):
    buf, stats = mf.buf, None
    for op, a, b in mf.iter_records(start, end):
        if op == R.OP_SCHEMA:
            s = R.parse_schema(buf, a, b)
            schemas[s.id] = s
        elif op == R.OP_CHANNEL:
            c = R.parse_channel(buf, a, b)
            channels[c.id] = c
        elif op == R.OP_STATISTICS:
            stats = R.parse_statistics(buf, a, b)
        elif op == R.OP_CHUNK_INDEX:
            chunk_idx.append(R.parse_chunk_index(buf, a, b))
        elif op == R.OP_ATTACHMENT_INDEX:
            att_idx.append(R.parse_attachment_index(buf, a, b))
        elif op == R.OP_METADATA_INDEX:
            md_idx.append(R.parse_metadata_index(buf, a, b))
    return stats


def _from_summary(mf, stats, schemas, channels, chunk_idx, att_idx, md_idx):
    """What the summary answers, with ``complete`` False when it does not answer everything."""
    buf = mf.buf
    complete = (
        stats is not None
        and len(channels) == stats.channel_count
        and len(schemas) == stats.schema_count
        and len(att_idx) == stats.attachment_count
        and len(md_idx) == stats.metadata_count
        and (stats.message_count == 0 or sum(stats.channel_message_counts.values()) == stats.message_count)
    )
    if not complete:
        return False, {}, [], [], None, 0, {}
    counts = {int(k): int(v) for k, v in stats.channel_message_counts.items()}
    attachments = [{"name": x.name, "media_type": x.media_type, "log_time": x.log_time,
                    "create_time": x.create_time, "size_bytes": x.data_size} for x in att_idx]
    metadata = []
    for x in md_idx:
        p = x.offset
        if not 8 <= p <= mf.size - 9:
            raise R.McapFormatError(f"metadata index points to byte {p}, outside the file", p)
        op, ln = R._REC.unpack_from(buf, p)
        if op != R.OP_METADATA or p + 9 + ln > mf.size:
            raise R.McapFormatError(f"metadata index points to byte {p}, not a metadata record", p)
        name, d = R.parse_metadata(buf, p + 9, p + 9 + ln)
        metadata.append({"name": name, "metadata": d})
    span = (stats.message_start_time, stats.message_end_time) if stats.message_count else None
    comp: dict[str, int] = defaultdict(int)
    for ci in chunk_idx:
        comp[ci.compression or "none"] += 1
    return True, counts, attachments, metadata, span, stats.chunk_count, comp


def _scan(path: Path, mf: R.McapFile):
    """Walk all records (chunks decompressed, messages counted, never decoded)."""
    buf = mf.buf
    schemas: dict[int, R.Schema] = {}
    channels: dict[int, R.Channel] = {}
    counts: dict[int, int] = defaultdict(int)
    attachments, metadata = [], []
    t_lo, t_hi = None, None
    n_chunks = 0
    comp: dict[str, int] = defaultdict(int)

    def on_s(s):
        schemas.setdefault(s.id, s)

    def on_c(c):
        channels.setdefault(c.id, c)

    def add_times(lts):
        nonlocal t_lo, t_hi
        if lts:
            lo, hi = min(lts), max(lts)
            t_lo = lo if t_lo is None else min(t_lo, lo)
            t_hi = hi if t_hi is None else max(t_hi, hi)

    in_summary = False
    for op, a, b in mf.iter_records():
        if op == R.OP_DATA_END:
            in_summary = True  # records after DataEnd are the summary (repeats)
        if op == R.OP_MESSAGE:
            if b - a < 22:
                raise R.McapFormatError(f"message record too short at byte {a - 9}", a - 9)
            c, _, lt, _ = R._MSG.unpack_from(buf, a)
            counts[c] += 1
            add_times([lt])
        elif op == R.OP_CHUNK:
            hdr = R.parse_chunk_header(buf, a, b, 0)
            data = mf.chunk_data(hdr, n_chunks, a - 9)
            n_chunks += 1
            comp[hdr.compression or "none"] += 1
            refs = R.walk_chunk(data, a - 9, n_chunks - 1, on_s, on_c)
            for c in refs.channel_id:
                counts[c] += 1
            add_times(refs.log_time)
        elif op == R.OP_SCHEMA:
            on_s(R.parse_schema(buf, a, b))
        elif op == R.OP_CHANNEL:
            on_c(R.parse_channel(buf, a, b))
        elif op == R.OP_ATTACHMENT and not in_summary:
            x = R.parse_attachment(buf, a, b, 0)
            attachments.append({"name": x.name, "media_type": x.media_type, "log_time": x.log_time,
                                "create_time": x.create_time, "size_bytes": len(x.data)})
        elif op == R.OP_METADATA and not in_summary:
            name, d = R.parse_metadata(buf, a, b)
            metadata.append({"name": name, "metadata": d})
    span = None if t_lo is None else (t_lo, t_hi)
    return schemas, channels, counts, attachments, metadata, span, n_chunks, comp
