"""Message decoders for MCAP channels, chosen from a registry by (schema encoding, schema name).

A decoder turns the messages of one MCAP channel into :class:`rigpipe.io.base.RawChannel`
arrays for the rig sensors mapped to its topic. Messages arrive in batches (one per
chunk), as offsets into a buffer, so a decoder can work on all of them at once
with numpy instead of one Python object per message.

Writing one (e.g. for CAN frames carried in MCAP)::

    from rigpipe.io.decoders import Decoder, register_decoder

    @register_decoder("ros2msg", "can_msgs/msg/Frame")
    class Ros2CanFrameDecoder(Decoder):
        def feed(self, batch):            # batch: MessageBatch
            ...                           # vectorised decode; keep arrays in self
        def finish(self):
            return [RawChannel(...), ...]  # one per sensor in self.sensors

    # make sure the module is imported: add it to DECODER_MODULES below

The MCAP reader calls ``cls(channel, sensors, rig, source)`` once per channel whose
topic a sensor maps, then ``feed`` for every batch, then ``finish``. Streaming
(:meth:`rigpipe.io.base.Reader.iter_blocks`): between batches it calls ``drain``, which
returns the RawChannel *fragments* decoded since the last call and forgets them (memory
bounded by what one drain holds); ``finish`` then returns the rest (a channel per sensor,
possibly empty). The default ``drain`` returns nothing: such a decoder accumulates and
hands everything on in ``finish`` (the CAN-frame decoders do). Raise
:class:`rigpipe.errors.InputError` (one line, naming ``self.source`` and the topic)
for malformed payloads. ``sensors`` may be empty for decoders registered with
``wants_all=True`` (decoders that map sensors by something other than the topic,
such as CAN signals: they receive every channel of their schema).
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar

import numpy as np

from rigpipe.errors import InputError


@dataclass
class ChannelInfo:
    """An MCAP channel with its schema."""

    id: int
    topic: str
    message_encoding: str
    metadata: dict
    schema_name: str
    schema_encoding: str
    schema_data: bytes


class MessageBatch:
    """Messages of one channel from one buffer (a decompressed chunk or the file itself).

    Attributes
    ----------
    buf : buffer (bytes, memoryview or mmap)
    offset, length : int64 arrays, payload i is ``buf[offset[i]:offset[i] + length[i]]``
    log_time, publish_time : int64 arrays (ns)
    sequence : int64 array
    index0 : index of the first message of the batch within its channel (for error messages)
    """

    __slots__ = ("buf", "offset", "length", "log_time", "publish_time", "sequence", "index0", "_u8")

    def __init__(self, buf, offset, length, log_time, publish_time, sequence, index0: int = 0):
        self.buf = buf
        self.offset = np.asarray(offset, np.int64)
        self.length = np.asarray(length, np.int64)
        self.log_time = np.asarray(log_time, np.int64)
        self.publish_time = np.asarray(publish_time, np.int64)
        self.sequence = np.asarray(sequence, np.int64)
        self.index0 = index0
        self._u8 = None

    def __len__(self) -> int:
        return int(self.offset.size)

    @property
    def u8(self) -> np.ndarray:
        """The whole buffer as a uint8 array (no copy)."""
        if self._u8 is None:
            self._u8 = np.frombuffer(self.buf, np.uint8)
        return self._u8

    def payload(self, i: int) -> memoryview:
        o = int(self.offset[i])
        return memoryview(self.buf)[o:o + int(self.length[i])]

    def rows(self, idx: np.ndarray, length: int) -> np.ndarray:
        """Payloads ``idx`` (all of size ``length``) as an (n, length) uint8 matrix.

        A strided view (no copy) when they are equally spaced in the buffer, else a gather.
        """
        offs = self.offset[idx]
        if offs.size == 0:
            return np.empty((0, length), np.uint8)
        u8 = self.u8
        if offs.size > 1:
            d = np.diff(offs)
            if d[0] >= length and np.all(d == d[0]):
                return np.lib.stride_tricks.as_strided(u8[offs[0]:], shape=(offs.size, length),
                                                       strides=(int(d[0]), 1), writeable=False)
        return u8[offs[:, None] + np.arange(length)]


class Decoder:
    """Base class of message decoders (see the module docstring)."""

    schema_encoding: ClassVar[str] = ""
    schema_name: ClassVar[str] = ""
    wants_all: ClassVar[bool] = False

    def __init__(self, channel: ChannelInfo, sensors: list, rig, source: str):
        self.channel = channel
        self.sensors = list(sensors)
        self.rig = rig
        self.source = source
        self.count = 0
        self.warnings: list[str] = []

    def error(self, what: str) -> InputError:
        return InputError(f"{self.source}: topic {self.channel.topic}: {what}")

    def time_source(self, sensor) -> str:
        return sensor.source.time_source or (self.rig.time_source if self.rig is not None else "header")

    def feed(self, batch: MessageBatch) -> None:
        raise NotImplementedError

    def finish(self) -> list:
        raise NotImplementedError

    def drain(self) -> list:
        """The fragments decoded since the last drain (see the module docstring); default none."""
        return []


_REGISTRY: dict[tuple[str, str], type[Decoder]] = {}


def register_decoder(schema_encoding: str, schema_name: str, wants_all: bool = False):
    """Class decorator: register a decoder for (schema encoding, schema name).

    ``schema_name="*"`` matches any schema of that encoding (lower priority).
    """

    def deco(cls: type[Decoder]) -> type[Decoder]:
        cls.schema_encoding = schema_encoding
        cls.schema_name = schema_name
        cls.wants_all = wants_all
        _REGISTRY[(schema_encoding, schema_name)] = cls
        return cls

    return deco


# Modules that register decoders on import. Add yours here (e.g. "rigpipe.io.can.mcap_frames").
DECODER_MODULES = [
    "rigpipe.io.decoders.ros2",
    "rigpipe.io.decoders.rigpipe_blocks",
    "rigpipe.io.can.mcap_frames",
]
_loaded = False


def _load() -> None:
    global _loaded
    if _loaded:
        return
    from rigpipe.io.base import import_plugin_modules

    import_plugin_modules(DECODER_MODULES)
    _loaded = True


def find_decoder(schema_encoding: str, schema_name: str) -> type[Decoder] | None:
    """The decoder class for a channel's schema, or None."""
    _load()
    return _REGISTRY.get((schema_encoding, schema_name)) or _REGISTRY.get((schema_encoding, "*"))


def all_decoders() -> dict[tuple[str, str], type[Decoder]]:
    _load()
    return dict(_REGISTRY)
