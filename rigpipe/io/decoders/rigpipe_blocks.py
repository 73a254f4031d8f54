"""Decoders of rigpipe's own block messages, json and protobuf encodings.

``SampledBlock`` -> one RawChannel per mapped sensor (``value`` or one column per axis);
``EncoderEdgeBlock`` -> kind ``encoder_edges`` with ``tick`` (raw, possibly wrapped)
and ``edge_index``. Each block's packed array is decoded with one ``np.frombuffer``;
per-sample times are built for all blocks at once at the end.
"""
from __future__ import annotations

import base64
import binascii
import json
import math

import numpy as np

from rigpipe.io import blocks
from rigpipe.io.base import RawChannel
from rigpipe.io.decoders import Decoder, register_decoder

_INT64_MAX = int(np.iinfo(np.int64).max)
_UINT64_MAX = 2**64 - 1


def _short(v) -> str:
    s = repr(v)
    return s if len(s) <= 40 else s[:37] + "..."


def _block_times(t0: np.ndarray, n: np.ndarray, rate: np.ndarray) -> np.ndarray:
    """Sample times of consecutive uniform blocks: ``t0[b] + round(k * 1e9 / rate[b])``."""
    total = int(n.sum())
    starts = np.cumsum(n) - n
    k = np.arange(total, dtype=np.int64) - np.repeat(starts, n)
    return np.repeat(t0, n) + np.rint(k * np.repeat(1e9 / rate, n)).astype(np.int64)


class BlockMessages:
    """Mixin for a :class:`~rigpipe.io.decoders.Decoder` of packed block messages (json or protobuf).

    Also used by the CAN-in-MCAP decoder (``rigpipe.CanFrameBlock``,
    :mod:`rigpipe.io.can.mcap_frames`). Set ``full_name`` (the protobuf message name) and,
    for messages outside ``rigpipe_blocks.proto``, ``default_fds()`` (the descriptor used
    when the channel's schema data is empty).
    """

    full_name = ""

    def default_fds(self) -> bytes | None:
        return None                                  # rigpipe_blocks.proto (blocks.file_descriptor_set)

    @property
    def is_json(self) -> bool:
        return self.channel.message_encoding == "json"

    def _parse(self, batch, i: int) -> dict:
        p = batch.payload(i)
        where = f"message {batch.index0 + i}"
        if self.is_json:
            try:
                d = json.loads(bytes(p))
            except ValueError as exc:
                raise self.error(f"{where}: malformed JSON ({exc})") from None
            if not isinstance(d, dict):
                raise self.error(f"{where}: expected a JSON object")
            return d
        from google.protobuf.message import DecodeError

        m = self._message_class()()
        try:
            m.ParseFromString(p)
        except DecodeError as exc:
            raise self.error(f"{where}: malformed protobuf {self.full_name} ({exc})") from None
        return {f.name: v for f, v in m.ListFields()}

    def _int(self, d: dict, key: str, where: str, default: int = 0, lo: int = -_INT64_MAX - 1,
             hi: int = _INT64_MAX) -> int:
        """An integer field in [lo, hi] (JSON: an integer, or an integral float below 2**53)."""
        v = d.get(key, default)
        if v is None:
            v = default
        if isinstance(v, float) and math.isfinite(v) and v.is_integer() and abs(v) < 2**53:
            v = int(v)
        if isinstance(v, bool) or not isinstance(v, int):
            raise self.error(f"{where}: field {key!r} must be an integer (got {_short(v)})")
        if not lo <= v <= hi:
            raise self.error(f"{where}: field {key!r} = {v} is outside [{lo}, {hi}]")
        return v

    def _float(self, d: dict, key: str, where: str, default: float = 0.0) -> float:
        """A finite number field."""
        v = d.get(key, default)
        if v is None:
            v = default
        if isinstance(v, bool) or not isinstance(v, (int, float)):
            raise self.error(f"{where}: field {key!r} must be a number (got {_short(v)})")
        try:
            f = float(v)
        except OverflowError:
            f = math.inf
        if not math.isfinite(f):
            raise self.error(f"{where}: field {key!r} must be finite (got {_short(v)})")
        return f

    def _str(self, d: dict, key: str, where: str, default: str = "") -> str:
        v = d.get(key, default)
        if v is None:
            return default
        if not isinstance(v, str):
            raise self.error(f"{where}: field {key!r} must be a string (got {_short(v)})")
        return v

    def _message_class(self):
        """The protobuf class from the channel's schema data (one-line error when it is not a usable
        FileDescriptorSet holding ``full_name``)."""
        try:
            return blocks.message_class(self.full_name, self.channel.schema_data or self.default_fds())
        except Exception as exc:   # DecodeError, TypeError (pool conflicts), KeyError (name missing), ...
            raise self.error(f"schema {self.full_name}: not a usable protobuf FileDescriptorSet "
                             f"({type(exc).__name__}: {str(exc)[:120]})") from None

    def _array(self, d: dict, key: str, dtype: str, where: str) -> np.ndarray:
        v = d.get(key)
        if v is None:
            return np.empty(0, np.dtype(dtype))
        if isinstance(v, list):
            dt = np.dtype(dtype)
            if not all(isinstance(x, (int, float)) and not isinstance(x, bool) for x in v):
                raise self.error(f"{where}: field {key!r}: not a flat list of numbers")
            if dt.kind in "iu":
                info = np.iinfo(dt)
                if not all(isinstance(x, int) for x in v) or (v and not info.min <= min(v) <= max(v) <= info.max):
                    raise self.error(f"{where}: field {key!r}: values must be integers in [{info.min}, {info.max}] "
                                     f"({dtype})")
            with np.errstate(all="ignore"):
                try:
                    return np.asarray(v, dtype=dt)
                except OverflowError:         # ints beyond float range: not a measurement
                    raise self.error(f"{where}: field {key!r}: values do not fit {dtype}") from None
        if not isinstance(v, (str, bytes, bytearray, memoryview)):
            raise self.error(f"{where}: field {key!r} must be packed bytes, base64 or a list (got {_short(v)})")
        if isinstance(v, str):
            try:
                v = base64.b64decode(v, validate=True)
            except (binascii.Error, ValueError):
                raise self.error(f"{where}: field {key!r} is not valid base64") from None
        dt = np.dtype(dtype)
        if len(v) % dt.itemsize:
            raise self.error(f"{where}: field {key!r} holds {len(v)} bytes, not a multiple of {dt.itemsize} ({dtype})")
        return np.frombuffer(v, dt)

    def _need(self, d: dict, keys, where: str) -> None:
        if self.is_json:
            for k in keys:
                if k not in d:
                    raise self.error(f"{where}: missing field {k!r}")


class _BlockDecoder(BlockMessages, Decoder):
    """Blocks of one channel: per block its payload array, start time, sample count and sequence number."""

    per_block: tuple[str, ...] = ("parts", "t0", "n", "seq")   # lists with one entry per block
    required: tuple[str, ...] = ()       # fields a JSON block must have
    rate_key = ""                        # the block's rate field (> 0)
    dtypes: tuple[str, ...] = ()         # packed array dtypes allowed
    default_dtype = ""
    dtype_label = "dtype"

    def __init__(self, channel, sensors, rig, source):
        super().__init__(channel, sensors, rig, source)
        if not self.is_json:      # an unusable schema fails here, before any message
            self._message_class()
        self.parts: list[np.ndarray] = []
        self.t0: list[int] = []
        self.n: list[int] = []
        self.seq: list[int] = []
        self.block0 = 0                  # blocks handed on by earlier drains (for error messages)

    def finish(self) -> list[RawChannel]:
        return self._build(final=True)

    def drain(self) -> list[RawChannel]:
        return [rc for rc in self._build(final=False) if rc.time_ns.size]

    def _forget(self) -> None:
        """Drop the blocks handed on (the per-block lists of the subclass too)."""
        self.block0 += len(self.n)
        for k in self.per_block:
            getattr(self, k).clear()

    def _open(self, batch, i: int) -> tuple[dict, str, str, float]:
        """Message ``i`` parsed and checked: (fields, where, dtype, rate)."""
        where = f"message {batch.index0 + i}"
        d = self._parse(batch, i)
        self._need(d, self.required, where)
        for k in ("t0_ns", self.rate_key):       # a null array is an empty one; a null time or rate is not
            if k in d and d[k] is None:
                raise self.error(f"{where}: field {k!r} is null")
        dtype = self._str(d, "dtype", where) or self.default_dtype
        if dtype not in self.dtypes:
            raise self.error(f"{where}: unsupported {self.dtype_label} {dtype!r} (one of {', '.join(self.dtypes)})")
        rate = self._float(d, self.rate_key, where)
        if not rate > 0:
            raise self.error(f"{where}: {self.rate_key} must be > 0 (got {rate})")
        return d, where, dtype, rate

    def _keep(self, batch, i: int, d: dict, part: np.ndarray) -> None:
        self.parts.append(part)
        where = f"message {batch.index0 + i}"
        self.t0.append(self._int(d, "t0_ns", where))
        self.n.append(len(part))
        self.seq.append(self._int(d, "seq", where, int(batch.sequence[i]), 0))


    def _check_end_times(self, steps: np.ndarray, ns_per_step: np.ndarray) -> None:
        """Each block's last time ``t0 + steps * ns_per_step`` must stay an int64 ns time."""
        with np.errstate(all="ignore"):
            end = np.asarray(self.t0, np.float64) + steps * ns_per_step
        bad = ~(np.abs(end) < 2.0**63 - 2**11)       # float64 resolution at 2**63 is 2**11 ns
        if bad.any():
            b = int(np.flatnonzero(bad)[0])
            raise self.error(f"block {self.block0 + b} (t0_ns {self.t0[b]}): its sample times run past the int64 ns range "
                             f"(ends near {end[b]:.4g} ns)")


class SampledBlockDecoder(_BlockDecoder):
    """SampledBlock: start time, sample rate, packed values, unit."""

    full_name = blocks.SAMPLED
    required = ("t0_ns", "rate_hz", "values")
    rate_key = "rate_hz"
    dtypes = blocks.SAMPLED_DTYPES
    default_dtype = "<f8"

    per_block = _BlockDecoder.per_block + ("rate",)

    def __init__(self, channel, sensors, rig, source):
        super().__init__(channel, sensors, rig, source)
        self.rate: list[float] = []
        self.rates: set[float] = set()     # every rate seen (over all drains)
        self.unit = None
        self.axes: tuple[str, ...] | None = None

    def feed(self, batch) -> None:
        for i in range(len(batch)):
            d, where, dtype, rate = self._open(batch, i)
            axes = d.get("axes") or ()
            if not isinstance(axes, (list, tuple)) or not all(isinstance(a, str) for a in axes):
                raise self.error(f"{where}: field 'axes' must be a list of names (got {_short(axes)})")
            axes = tuple(axes)
            if self.axes is None:
                self.axes = axes
            elif axes != self.axes:
                raise self.error(f"{where}: axes changed from {list(self.axes)} to {list(axes)}")
            unit = self._str(d, "unit", where)
            if self.unit is None:
                self.unit = unit
            elif unit != self.unit:
                raise self.error(f"{where}: unit changed from {self.unit!r} to {unit!r}")
            v = self._array(d, "values", dtype, where)
            w = max(1, len(axes))
            if v.size % w:
                raise self.error(f"{where}: {v.size} values do not fill {w} axes")
            self._keep(batch, i, d, v.reshape(-1, w))
            self.rate.append(rate)
            self.rates.add(rate)
            if self.rate0 is None:
                self.rate0 = rate
        self.count += len(batch)

    rate0 = None

    def _build(self, final: bool) -> list[RawChannel]:
        axes = self.axes or ()
        if self.parts:
            self._check_end_times(np.asarray(self.n, np.float64) - 1, 1e9 / np.asarray(self.rate))
            vals = np.concatenate(self.parts).astype(np.float64)
            t = _block_times(np.asarray(self.t0, np.int64), np.asarray(self.n, np.int64), np.asarray(self.rate))
        else:
            vals = np.empty((0, max(1, len(axes))))
            t = np.empty(0, np.int64)
        seq = np.asarray(self.seq, np.int64)
        self._forget()
        rates = self.rates
        nominal = self.rate0 if len(rates) == 1 else None
        if len(rates) > 1 and final:
            self.warnings.append(f"{self.source}: topic {self.channel.topic}: sample rate changes between blocks "
                                 f"({sorted(rates)[:4]} Hz); gaps use the median period")
        out = []
        for s in self.sensors:
            fld = s.source.field
            if axes:
                if fld:
                    if fld not in axes:
                        raise self.error(f"sensor {s.name}: field {fld!r} is not an axis of the block "
                                         f"(axes: {', '.join(axes)})")
                    cols = {"value": vals[:, axes.index(fld)].copy()}
                else:
                    cols = {a: vals[:, j].copy() for j, a in enumerate(axes)}
            else:
                cols = {"value": vals[:, 0]}
            meta = {"topic": self.channel.topic, "encoding": self.channel.message_encoding,
                    "schema": self.full_name, "nominal_rate_hz": nominal, "clock": "device"}
            out.append(RawChannel(s.name, s.kind, t, cols, self.unit or (s.calibration.unit or ""), meta, seq))
        return out


class EncoderEdgeBlockDecoder(_BlockDecoder):
    """EncoderEdgeBlock: counter clock, raw counter ticks of consecutive edges, first edge index."""

    full_name = blocks.EDGES
    required = ("t0_ns", "counter_clock_hz", "ticks", "first_edge_index")
    rate_key = "counter_clock_hz"
    dtypes = blocks.TICK_DTYPES
    default_dtype = "<u4"
    dtype_label = "tick dtype"

    per_block = _BlockDecoder.per_block + ("first", "rng")

    def __init__(self, channel, sensors, rig, source):
        super().__init__(channel, sensors, rig, source)
        self.first: list[int] = []
        self.rng: list[int] = []
        self.ranges: set[int] = set()      # every counter range seen (over all drains)
        self.clock: float | None = None

    def _range(self, d: dict, dtype: str, where: str = "") -> int:
        r = self._int(d, "counter_range", where, 0, 0, _UINT64_MAX)
        if r:
            return r
        for s in self.sensors:
            if s.calibration.counter_range:
                return int(s.calibration.counter_range)
        return 1 << (8 * np.dtype(dtype).itemsize)

    def feed(self, batch) -> None:
        for i in range(len(batch)):
            d, where, dtype, clk = self._open(batch, i)
            if self.clock is None:
                self.clock = clk
            elif clk != self.clock:
                raise self.error(f"{where}: counter_clock_hz changed from {self.clock} to {clk}")
            tk = self._array(d, "ticks", dtype, where)
            rng = self._range(d, dtype, where)
            if tk.size and int(tk.max()) >= rng:
                raise self.error(f"{where}: tick {int(tk.max())} is outside the counter range {rng}")
            if tk.dtype.kind == "u" and tk.dtype.itemsize == 8:
                # uint64 ticks (counters wider than 32 bits): counts are kept exact as int64
                if tk.size and int(tk.max()) > _INT64_MAX:
                    raise self.error(f"{where}: tick {int(tk.max())} does not fit in int64 "
                                     f"(max {_INT64_MAX}); ticks are kept as exact int64 counts")
                tk = tk.view(np.dtype(tk.dtype.str.replace("u", "i")))
            self._keep(batch, i, d, tk)  # a view of the payload; widened to int64 once, in finish
            self.first.append(self._int(d, "first_edge_index", where, 0, 0, _INT64_MAX - int(tk.size)))
            self.rng.append(rng)
            self.ranges.add(rng)
        self.count += len(batch)

    def _build(self, final: bool) -> list[RawChannel]:
        if self.parts:
            ticks = np.concatenate(self.parts, dtype=np.int64, casting="safe")
            edge_index = np.empty(ticks.size, np.int64)
            t = np.empty(ticks.size, np.int64)
            ns_per_tick = 1e9 / self.clock
            exact = float(ns_per_tick).is_integer()
            pos = 0
            for t0, first, n, rng in zip(self.t0, self.first, self.n, self.rng):
                if not n:
                    continue
                sl = slice(pos, pos + n)
                tk = ticks[sl]
                edge_index[sl] = np.arange(first, first + n, dtype=np.int64)
                since = t[sl]
                np.subtract(tk, tk[0], out=since)  # ticks since the block's first edge
                if since.min() < 0:                # a rollover inside the block (ticks are < rng)
                    if rng > _INT64_MAX:
                        raise self.error(f"block with first edge {first}: ticks step backwards in a {rng.bit_length() - 1}-bit "
                                         "counter (a rollover beyond int64 cannot be kept exact)")
                    np.mod(since, rng, out=since)
                hi = float(since.max()) * ns_per_tick
                if not (hi < 2.0**63 - 2**11 and t0 + hi < 2.0**63 - 2**11):
                    raise self.error(f"block with first edge {first} (t0_ns {t0}): its edge times run past the "
                                     f"int64 ns range ({hi:.4g} ns after t0)")
                if exact:                           # e.g. 40 MHz: 25 ns per tick, exact in int64
                    since *= int(ns_per_tick)
                else:
                    since[:] = np.rint(since * ns_per_tick).astype(np.int64)
                since += t0
                pos += n
        else:
            ticks = edge_index = t = np.empty(0, np.int64)
        seq = np.asarray(self.seq, np.int64)
        self._forget()
        ranges = self.ranges
        out = []
        for s in self.sensors:
            cal = s.calibration
            if final and cal.counter_clock_hz and self.clock and cal.counter_clock_hz != self.clock:
                self.warnings.append(f"{self.source}: sensor {s.name}: blocks say counter_clock_hz={self.clock:g}, "
                                     f"the rig says {cal.counter_clock_hz:g}; using the recording's")
            meta = {"topic": self.channel.topic, "encoding": self.channel.message_encoding,
                    "schema": self.full_name, "counter_clock_hz": self.clock or cal.counter_clock_hz,
                    "lines_per_rev": cal.lines_per_rev, "shaft": s.shaft, "clock": "device",
                    "nominal_rate_hz": None}
            if len(ranges) == 1:
                meta["counter_range"] = next(iter(ranges))
            elif ranges:
                raise self.error(f"sensor {s.name}: counter_range differs between blocks ({sorted(ranges)[:4]})")
            out.append(RawChannel(s.name, "encoder_edges", t, {"tick": ticks, "edge_index": edge_index}, "count",
                                  meta, seq))
        return out


for _enc in ("protobuf", "jsonschema"):
    register_decoder(_enc, blocks.SAMPLED)(type(f"SampledBlockDecoder_{_enc}", (SampledBlockDecoder,), {}))
    register_decoder(_enc, blocks.EDGES)(type(f"EncoderEdgeBlockDecoder_{_enc}", (EncoderEdgeBlockDecoder,), {}))
