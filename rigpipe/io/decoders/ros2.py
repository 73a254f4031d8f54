"""Batch decoders of ROS 2 (``cdr``) messages: JointState, Imu, Vector3Stamped, Float64, Temperature,
FluidPressure.

Decoding one Python object per message (as mcap-ros2-support does) is the slow
part of reading a ROS 2 recording. Here the first message of a batch is parsed
in Python to find its *layout*: where the stamp and the float64 fields sit, and
which bytes are structure (string lengths, names, counts, padding). Every other
message of the same length whose structural bytes are identical has the same
layout, which is checked for all of them at once with numpy; their fields are
then read as strided views. Messages that differ start a new layout group, so
any mix of layouts decodes correctly (just slower when every message differs).

CDR rules (OMG DDS-XTypes v1.3 §7.4.3, XCDR1): primitives aligned to their size
from the end of the 4-byte encapsulation header; ``00 01`` = little endian,
``00 00`` = big endian; strings ``uint32 length (incl. NUL)`` + bytes; sequences
``uint32 count`` + elements.
"""
from __future__ import annotations

import struct

import numpy as np

from rigpipe.errors import did_you_mean
from rigpipe.io.base import RawChannel
from rigpipe.io.decoders import Decoder, register_decoder


class _Malformed(Exception):
    pass


class _Layout:
    """Parse one CDR message, recording field positions and the structural byte mask."""

    def __init__(self, b: memoryview):
        if len(b) < 4:
            raise _Malformed("shorter than the CDR encapsulation header")
        kind = bytes(b[0:2])
        if kind == b"\x00\x01":
            self.e = "<"
        elif kind == b"\x00\x00":
            self.e = ">"
        else:
            raise _Malformed(f"unsupported CDR encapsulation {bytes(b[0:4]).hex()}")
        self.b = b
        self.n = len(b)
        self.pos = 4
        self.values = np.zeros(self.n, bool)   # True where the byte is field data, not structure
        self.fields: dict[str, tuple[int, int]] = {}  # name -> (offset, count of float64)

    def _align(self, k: int) -> None:
        self.pos += (-(self.pos - 4)) % k

    def _take(self, k: int) -> int:
        p = self.pos
        if p + k > self.n:
            raise _Malformed(f"runs past the end of the message at byte {p}")
        self.pos += k
        return p

    def u32(self) -> int:
        self._align(4)
        p = self._take(4)
        return struct.unpack_from(self.e + "I", self.b, p)[0]

    def stamp(self) -> None:
        self._align(4)
        p = self._take(8)
        self.values[p:p + 8] = True
        self.fields["stamp"] = (p, 0)

    def string(self) -> str:
        k = self.u32()
        p = self._take(k)
        return bytes(self.b[p:p + max(0, k - 1)]).decode("utf-8", "replace")

    def f64s(self, name: str, count: int) -> None:
        if count:
            self._align(8)
        p = self._take(8 * count)
        self.values[p:p + 8 * count] = True
        self.fields[name] = (p, count)

    def f64_seq(self, name: str) -> int:
        c = self.u32()
        if c > self.n:
            raise _Malformed(f"sequence {name} claims {c} elements")
        self.f64s(name, c)
        return c

    def header(self) -> None:
        self.stamp()
        self.frame_id = self.string()

    def end(self) -> None:
        if self.pos > self.n:
            raise _Malformed("truncated")


def _layout_joint_state(b):
    L = _Layout(b)
    L.header()
    n = L.u32()
    if n > L.n:
        raise _Malformed(f"claims {n} joint names")
    L.names = [L.string() for _ in range(n)]
    for f in ("position", "velocity", "effort"):
        L.f64_seq(f)
    L.end()
    return L


def _layout_imu(b):
    L = _Layout(b)
    L.header()
    for f, c in (("orientation", 4), ("orientation_covariance", 9), ("angular_velocity", 3),
                 ("angular_velocity_covariance", 9), ("linear_acceleration", 3),
                 ("linear_acceleration_covariance", 9)):
        L.f64s(f, c)
    L.end()
    return L


def _layout_vector3_stamped(b):
    L = _Layout(b)
    L.header()
    L.f64s("vector", 3)
    L.end()
    return L


def _layout_float64(b):
    L = _Layout(b)
    L.f64s("data", 1)
    L.end()
    return L


class _CdrBatchDecoder(Decoder):
    """Template-grouped batch decoding; subclasses define the layout and the sensor mapping."""

    layout_fn = None
    has_header = True

    def __init__(self, channel, sensors, rig, source):
        super().__init__(channel, sensors, rig, source)
        self.parts: dict[str, list[np.ndarray]] = {}
        self.groups = 0

    def _wanted(self) -> list[str]:
        raise NotImplementedError

    def feed(self, batch) -> None:
        n = len(batch)
        if n == 0:
            return
        remaining = np.arange(n)
        lengths = batch.length
        out_stamp = np.empty(n, np.int64)
        out: dict[str, np.ndarray] = {}
        while remaining.size:
            i0 = int(remaining[0])
            try:
                L = type(self).layout_fn(batch.payload(i0))
            except _Malformed as exc:
                raise self.error(f"message {batch.index0 + i0}: malformed {self.channel.schema_name} ({exc})") from None
            self._check_layout(L, batch.index0 + i0)
            Ln = L.n
            cand = remaining[lengths[remaining] == Ln]
            rows = batch.rows(cand, Ln)
            struct_cols = np.flatnonzero(~L.values)
            tmpl = np.frombuffer(bytes(batch.payload(i0)), np.uint8)
            if struct_cols.size:
                same = np.all(rows[:, struct_cols] == tmpl[struct_cols], axis=1)
            else:
                same = np.ones(cand.size, bool)
            members = cand[same]
            mrows = rows[same] if not same.all() else rows
            e = L.e
            if self.has_header:
                p = L.fields["stamp"][0]
                sec = np.ascontiguousarray(mrows[:, p:p + 4]).view(e + "i4")[:, 0].astype(np.int64)
                nsec = np.ascontiguousarray(mrows[:, p + 4:p + 8]).view(e + "u4")[:, 0].astype(np.int64)
                out_stamp[members] = sec * 1_000_000_000 + nsec
            for name in self._wanted():
                off, cnt = L.fields.get(name, (0, 0))
                if name not in out:
                    out[name] = np.full((n, cnt), np.nan)
                elif out[name].shape[1] != cnt:
                    raise self.error(f"message {batch.index0 + i0}: field {name} has {cnt} elements, "
                                     f"earlier messages {out[name].shape[1]}")
                if cnt:
                    out[name][members] = np.ascontiguousarray(mrows[:, off:off + 8 * cnt]).view(e + "f8")
            self.groups += 1
            keep = np.ones(n, bool)
            keep[members] = False
            remaining = remaining[keep[remaining]]
        times = {"header": out_stamp if self.has_header else batch.log_time,
                 "log": batch.log_time, "publish": batch.publish_time}
        for k, v in times.items():
            self.parts.setdefault("time_" + k, []).append(v.copy())
        for k, v in out.items():
            self.parts.setdefault(k, []).append(v)
        self.count += n

    def _check_layout(self, L, index: int) -> None:
        pass

    def drain(self) -> list:
        """The channels of the messages fed since the last drain (``finish`` on them), then forgotten."""
        out = [rc for rc in self.finish() if rc.time_ns.size]
        self.parts = {}
        return out

    def _cat(self, key: str, width: int | None = None) -> np.ndarray:
        p = self.parts.get(key)
        if not p:
            return np.empty((0, width or 0)) if width is not None else np.empty(0, np.int64)
        return np.concatenate(p)

    def _time(self, sensor) -> np.ndarray:
        src = self.time_source(sensor)
        if src == "header" and not self.has_header:
            src = "log"
        return self._cat("time_" + src)

    def _meta(self, sensor, extra=None) -> dict:
        src = self.time_source(sensor)
        if src == "header" and not self.has_header:
            src = "log"
        m = {"topic": self.channel.topic, "encoding": "cdr", "schema": self.channel.schema_name,
             "clock": {"header": "device", "log": "logger", "publish": "publisher"}[src], "time_source": src,
             "nominal_rate_hz": None}
        m.update(extra or {})
        return m


@register_decoder("ros2msg", "sensor_msgs/msg/JointState")
class JointStateDecoder(_CdrBatchDecoder):
    """JointState: encoder angles (or velocities/efforts) by joint name."""

    layout_fn = staticmethod(_layout_joint_state)

    def __init__(self, channel, sensors, rig, source):
        super().__init__(channel, sensors, rig, source)
        self.names: list[str] | None = None

    def _wanted(self):
        return [f for f in ("position", "velocity", "effort")
                if any((s.source.field or "position") == f for s in self.sensors)]

    def _check_layout(self, L, index):
        if self.names is None:
            self.names = L.names
            for s in self.sensors:
                if s.source.joint is None:
                    raise self.error(f"sensor {s.name}: JointState topic needs 'joint' (joints: {', '.join(L.names)})")
                if s.source.joint not in L.names:
                    raise self.error(f"sensor {s.name}: joint {s.source.joint!r} not in the JointState names "
                                     f"{L.names}{did_you_mean(s.source.joint, L.names)}")
        elif L.names != self.names:
            raise self.error(f"message {index}: joint names changed from {self.names} to {L.names}")

    def finish(self):
        out = []
        for s in self.sensors:
            fld = s.source.field or "position"
            if fld not in ("position", "velocity", "effort"):
                raise self.error(f"sensor {s.name}: field {fld!r} is not a JointState array "
                                 "(position, velocity, effort)")
            arr = self._cat(fld, len(self.names or []))
            j = (self.names or []).index(s.source.joint) if self.names else 0
            v = arr[:, j] if arr.size else np.empty(0)
            unit = s.calibration.unit or ("rad" if fld == "position" else "")
            if s.kind == "encoder" and fld == "position":
                kind = "encoder_position"
                if unit == "count":
                    cols = {"count": np.rint(v).astype(np.int64)}
                else:
                    cols = {"angle_rad": v * (np.pi / 180.0 if unit == "deg" else 1.0)}
                    unit = "rad"
            else:
                kind = s.kind
                cols = {"value": v}
            meta = self._meta(s, {"joint": s.source.joint, "field": fld, "shaft": s.shaft,
                                  "lines_per_rev": s.calibration.lines_per_rev})
            out.append(RawChannel(s.name, kind, self._time(s), cols, unit, meta))
        return out


class _VectorDecoder(_CdrBatchDecoder):
    vector_fields: tuple[str, ...] = ()
    default_field = ""
    default_unit = ""

    def _split(self, s):
        fld = s.source.field or self.default_field
        base, _, axis = fld.partition(".")
        if base not in self.vector_fields:
            raise self.error(f"sensor {s.name}: field {fld!r} is not one of "
                             f"{', '.join(f + '[.x|.y|.z]' for f in self.vector_fields)}")
        if axis and axis not in ("x", "y", "z"):
            raise self.error(f"sensor {s.name}: field {fld!r}: axis must be x, y or z")
        return base, axis

    def _wanted(self):
        return sorted({self._split(s)[0] for s in self.sensors})

    def finish(self):
        out = []
        for s in self.sensors:
            base, axis = self._split(s)
            arr = self._cat(base, 3)
            if axis:
                cols = {"value": arr[:, "xyz".index(axis)].copy()}
            else:
                cols = {a: arr[:, j].copy() for j, a in enumerate("xyz")}
            unit = s.calibration.unit or self.default_unit
            out.append(RawChannel(s.name, s.kind, self._time(s), cols, unit, self._meta(s, {"field": base})))
        return out


@register_decoder("ros2msg", "sensor_msgs/msg/Imu")
class ImuDecoder(_VectorDecoder):
    """Imu: ``linear_acceleration`` (m/s^2, default) or ``angular_velocity`` (rad/s)."""

    layout_fn = staticmethod(_layout_imu)
    vector_fields = ("linear_acceleration", "angular_velocity")
    default_field = "linear_acceleration"

    def finish(self):
        out = super().finish()
        for rc, s in zip(out, self.sensors):
            if not s.calibration.unit:
                rc.unit = "m/s^2" if self._split(s)[0] == "linear_acceleration" else "rad/s"
        return out


@register_decoder("ros2msg", "geometry_msgs/msg/Vector3Stamped")
class Vector3StampedDecoder(_VectorDecoder):
    """Vector3Stamped: ``vector`` (unit from the sensor calibration, m/s^2 for accelerometers)."""

    layout_fn = staticmethod(_layout_vector3_stamped)
    vector_fields = ("vector",)
    default_field = "vector"

    def finish(self):
        out = super().finish()
        for rc, s in zip(out, self.sensors):
            if not rc.unit and s.kind == "accelerometer":
                rc.unit = "m/s^2"
        return out


@register_decoder("ros2msg", "std_msgs/msg/Float64")
class Float64Decoder(_CdrBatchDecoder):
    """Float64: a scalar channel (no header: time is the log or publish time)."""

    layout_fn = staticmethod(_layout_float64)
    has_header = False

    def _wanted(self):
        return ["data"]

    def finish(self):
        out = []
        for s in self.sensors:
            if s.source.field not in (None, "data"):
                raise self.error(f"sensor {s.name}: Float64 has only the field 'data' (got {s.source.field!r})")
            arr = self._cat("data", 1)
            kind = s.kind if s.kind != "encoder" else "encoder_position"
            cols = {"value": arr[:, 0]} if kind != "encoder_position" else {"angle_rad": arr[:, 0]}
            out.append(RawChannel(s.name, kind, self._time(s), cols, s.calibration.unit or "",
                                  self._meta(s, {"field": "data"})))
        return out


class _ScalarStampedDecoder(_CdrBatchDecoder):
    """A header + one float64 value (+ variance): sensor_msgs Temperature, FluidPressure."""

    value_field = ""
    default_unit = ""

    def _wanted(self):
        return [self.value_field]

    def finish(self):
        out = []
        for s in self.sensors:
            if s.source.field not in (None, self.value_field):
                raise self.error(f"sensor {s.name}: {self.channel.schema_name} has the field "
                                 f"{self.value_field!r} (got {s.source.field!r})")
            arr = self._cat(self.value_field, 1)
            out.append(RawChannel(s.name, s.kind, self._time(s), {"value": arr[:, 0]},
                                  s.calibration.unit or self.default_unit,
                                  self._meta(s, {"field": self.value_field, "quantity": s.quantity})))
        return out


def _layout_scalar(field: str):
    def layout(b):
        L = _Layout(b)
        L.header()
        L.f64s(field, 1)
        L.f64s("variance", 1)
        L.end()
        return L
    return layout


@register_decoder("ros2msg", "sensor_msgs/msg/Temperature")
class TemperatureDecoder(_ScalarStampedDecoder):
    """Temperature: ``temperature`` in degrees Celsius (the message's definition), header stamp."""

    layout_fn = staticmethod(_layout_scalar("temperature"))
    value_field = "temperature"
    default_unit = "degC"


@register_decoder("ros2msg", "sensor_msgs/msg/FluidPressure")
class FluidPressureDecoder(_ScalarStampedDecoder):
    """FluidPressure: ``fluid_pressure`` in Pa, header stamp."""

    layout_fn = staticmethod(_layout_scalar("fluid_pressure"))
    value_field = "fluid_pressure"
    default_unit = "Pa"
