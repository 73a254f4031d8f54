"""Rig sensors from CAN frames: the ``[can]`` table and ``can_signal`` sensors → ``RawChannel``.

A CAN rig description names its databases and maps each sensor to a
``MESSAGE.SIGNAL``::

    [can]
    databases = ["rig_encoders.dbc"]          # relative to the rig file
    buses = { rig = 1 }                       # optional names for bus numbers

    [[sensors]]
    name = "enc_pinion"
    kind = "encoder"
    shaft = "pinion"
    can_signal = "ENC_PINION_POS.Position"
    bus = 1                                   # 1-based, or a name from [can].buses / "can0"
    time_signal = "ENC_PINION_POS.Timestamp"  # device clock (preferred)
    sequence_signal = "ENC_PINION_POS.Counter"
    calibration = { lines_per_rev = 4096, counter_range = 409600, unit = "count" }

Encoders become ``encoder_position`` channels with an int64 ``count`` column
(wrapped; the store unwraps at ``counter_range``) or ``angle_rad`` when the
calibration unit is ``deg``/``rad``; every other sensor a ``value`` column in
the signal's unit. Relative database paths are looked up beside the rig file
first, then among the bundled databases in ``schemas/can/``.
"""
from __future__ import annotations

import math
from collections import Counter
from pathlib import Path

import numpy as np

from rigpipe.errors import InputError
from rigpipe.io.base import RawChannel, ReadResult
from rigpipe.io.can.database import CanDatabase, load_databases
from rigpipe.io.can.decode import DecodeResult, decode_frames
from rigpipe.io.can.encoders import (
    device_time_ns, jitter_acceleration_noise, receive_jitter_ns, sequence_numbers, sync_time_ns)
from rigpipe.io.can.frames import BusLoad, FrameArrays

BUNDLED = Path(__file__).resolve().parents[3] / "schemas" / "can"
KIND_MAP = {"encoder": "encoder_position", "accelerometer": "accelerometer", "displacement": "displacement",
            "torque": "torque", "speed": "speed", "temperature": "temperature", "scalar": "scalar"}


def database_paths(rig, rig_dir: Path | None) -> list[Path]:
    """The rig's CAN databases, resolved (beside the rig file, then ``schemas/can/``)."""
    can = getattr(rig, "can", None)
    if can is None or not can.databases:
        return []
    out = []
    for d in can.databases:
        p = Path(d)
        cands = [p] if p.is_absolute() else [
            *(x / p for x in (can.base_dir, rig_dir) if x is not None), BUNDLED / p, BUNDLED / p.name]
        hit = next((c for c in cands if c.exists()), None)
        if hit is None:
            raise InputError(f"{rig.source}: can.databases: {d!r} not found (looked beside the rig file "
                             f"and in {BUNDLED})")
        out.append(hit)
    return out


def _raw_sensor(rig, name: str) -> dict:
    for s in rig.table.get("sensors", []):
        if s.get("name") == name:
            return s
    return {}


def _companion_signal(db: CanDatabase, rig, sensor, raw: dict, key: str, msg):
    """The signal named by ``raw[key]`` (``sequence_signal``, ``time_signal``), which must be in ``msg``."""
    m, sig = db.signal(raw[key])
    if m.name != msg.name:
        raise InputError(f"{rig.source}: sensors '{sensor.name}'.{key}: must be in message {msg.name}")
    return sig


def resolve_bus(bus, rig, report: dict) -> int | None:
    """Bus → 1-based channel number (``None`` = any)."""
    if bus is None:
        return None
    can = getattr(rig, "can", None)
    if isinstance(bus, str) and can is not None and bus in can.buses:
        bus = can.buses[bus]
    if isinstance(bus, int):
        return bus
    names = report.get("channels", {})
    if bus in names:
        return int(names[bus])
    raise InputError(f"{rig.source}: bus {bus!r}: not a bus number, a name in [can].buses, "
                     f"or an interface in the log ({', '.join(names) or 'none'})")


class _Merged:
    """One message's decoded frames over all batches: times, the kept signals, counts."""

    def __init__(self, name: str):
        self.name = name
        self.counts: dict = {"frames": 0, "short_frames": 0, "undecodable_mux_frames": 0,
                             "undecodable_mux_values": {}}
        self._t: list = []
        self._sig: dict[str, tuple[list, list]] = {}

    def add(self, dm, keep: set | None) -> None:
        c = self.counts
        for k in ("frames", "short_frames", "undecodable_mux_frames"):
            c[k] += int(dm.counts[k])
        for mux, vals in dm.counts["undecodable_mux_values"].items():
            d = c["undecodable_mux_values"].setdefault(mux, {})
            for v, n in vals.items():
                d[v] = d.get(v, 0) + n
        if keep:
            self._t.append(dm.time_ns)
            for s in keep:
                v, ok = dm.signal(s)
                vs, oks = self._sig.setdefault(s, ([], []))
                vs.append(v)
                oks.append(ok)

    @property
    def time_ns(self) -> np.ndarray:
        if len(self._t) != 1:
            self._t = [np.concatenate(self._t) if self._t else np.zeros(0, np.int64)]
        return self._t[0]

    def signal(self, name: str) -> tuple[np.ndarray, np.ndarray]:
        """``(values, valid)`` of a kept signal over every batch."""
        vs, oks = self._sig[name]
        if len(vs) != 1:
            self._sig[name] = vs, oks = [np.concatenate(vs)], [np.concatenate(oks)]
        return vs[0], oks[0]


class CanDecodeStream:
    """The rig's CAN sensors decoded from frame batches, keeping only what their channels need.

    ``feed(frames)`` once per batch (any number, file order), then :meth:`channels`. Per batch
    the frames are decoded (:func:`~rigpipe.io.can.decode.decode_frames`, per bus a sensor
    uses) and only the times and values of the signals the sensors map (value, sequence and
    time signals) are kept, with the counts (bus load, unknown identifiers, short frames,
    multiplexer values); the frames themselves can go. :func:`channels_from_frames` is one
    batch of this; the streamed BLF read is many, with the same result.
    """

    def __init__(self, rig, *, rig_dir: Path | None = None, db: CanDatabase | None = None,
                 report: dict | None = None):
        self.rig, self.db = rig, db
        self.load = BusLoad()
        self.n_err = 0
        self.buses: list = []
        self.keep: dict[tuple, set] = {}
        self.msgs: dict = {}                              # bus -> name -> _Merged
        self.unknown: dict = {}
        self.dstats: dict = {}
        self.where: dict[tuple, dict] = {}                # (frame_id, extended) -> {bus: data frames}
        self.bus_of: dict[str, int | None] = {}
        self.can_sensors: list = []
        if rig is None:
            return
        if db is None:
            paths = database_paths(rig, rig_dir)
            self.db = db = load_databases(paths) if paths else None
        self.can_sensors = [s for s in rig.sensors if s.source.is_can]
        if self.can_sensors and db is None:
            raise InputError(f"{rig.source}: sensors use can_signal but [can] databases is empty")
        for s in self.can_sensors:
            bus = resolve_bus(s.source.bus, rig, report or {})
            self.bus_of[s.name] = bus
            msg, sig = db.signal(s.source.can_signal)
            raw = _raw_sensor(rig, s.name)
            names = {sig.name}
            for key in ("sequence_signal", "time_signal"):
                if raw.get(key):
                    names.add(_companion_signal(db, rig, s, raw, key, msg).name)
            self.keep.setdefault((bus, msg.name), set()).update(names)
            self.where.setdefault((int(msg.frame_id), bool(msg.is_extended_frame)), {})
            if bus not in self.buses:
                self.buses.append(bus)
        if not self.buses and db is not None:
            self.buses.append(None)

    def feed(self, frames: FrameArrays) -> None:
        """Decode one batch of frames (in file order)."""
        self.load.add(frames)
        self.n_err += int(frames.is_error.sum())
        if self.rig is None or self.db is None or not len(frames):
            return
        data = ~frames.is_error & ~frames.is_remote
        for (fid, ext), d in self.where.items():
            m = data & (frames.arbitration_id == np.uint32(fid)) & (frames.is_extended == ext)
            if m.any():
                for b, c in zip(*np.unique(frames.channel[m], return_counts=True)):
                    d[int(b)] = d.get(int(b), 0) + int(c)
        for bus in self.buses:
            res = decode_frames(frames, self.db, channel=bus)
            self.unknown.setdefault(bus, Counter()).update(res.unknown)
            st = self.dstats.setdefault(bus, {})
            for k, v in res.stats.items():
                st[k] = st.get(k, 0) + v
            per = self.msgs.setdefault(bus, {})
            for name, dm in res.messages.items():
                per.setdefault(name, _Merged(name)).add(dm, self.keep.get((bus, name)))

    def decoded(self, bus) -> DecodeResult:
        """The decode result of every batch for one bus (messages are :class:`_Merged`)."""
        empty = {"data_frames": 0, "decoded_frames": 0, "unknown_frames": 0, "short_frames": 0,
                 "undecodable_mux_frames": 0}
        return DecodeResult(dict(self.msgs.get(bus, {})), self.unknown.get(bus, Counter()),
                            dict(self.dstats.get(bus, empty)))

    def absent(self, msg, report: dict) -> str:
        """Where the frames of ``msg`` are instead (for the error naming a sensor without data)."""
        d = self.where.get((int(msg.frame_id), bool(msg.is_extended_frame)), {})
        if not d:
            return f"the log holds no frame with identifier 0x{msg.frame_id:X}"
        hint = ""
        if report.get("format") == "csv":
            hint = " (a python-can CSV has no channel column: all its frames are bus 1)"
        return f"its {sum(d.values())} frame(s) are on bus {', '.join(str(b) for b in sorted(d))}{hint}"

    def channels(self, report: dict, *, source: str = "", rig_toml: str | None = None,
                 salvage: bool | None = None) -> ReadResult:
        """The :class:`ReadResult` of every batch fed (see :func:`channels_from_frames`)."""
        rig, db = self.rig, self.db
        warnings = list(report.get("warnings", []))
        stats = {k: v for k, v in report.items() if k != "warnings"}
        kbps = None
        if rig is not None:
            kbps = (rig.table.get("can") or {}).get("bitrate_kbps")
        stats["bus"] = self.load.result(bitrate=float(kbps or 500.0) * 1e3)
        n_err = self.n_err
        if n_err:
            warnings.append(f"{Path(source).name}: {n_err} error frame(s) on the bus "
                            f"(per bus: { {b: d['error_frames'] for b, d in stats['bus'].items()} })")
        channels: list[RawChannel] = []
        if rig is None:
            return ReadResult(channels, rig_toml=rig_toml, warnings=warnings, stats=stats)
        can_sensors = self.can_sensors
        if stats.get("format") != "mcap":     # a CAN log holds nothing but CAN frames
            for s in rig.sensors:
                if not s.source.is_can:
                    warnings.append(f"sensor {s.name}: maps topic {s.source.topic!r}, which a CAN log does not have; "
                                    f"not read")
        decoded: dict = {}

        def dec_for(bus) -> DecodeResult:
            if bus not in decoded:
                decoded[bus] = self.decoded(bus)
            return decoded[bus]

        used_msgs = set()
        empty: list[str] = []
        for s in can_sensors:
            raw = _raw_sensor(rig, s.name)
            bus = self.bus_of[s.name]
            msg, sig = db.signal(s.source.can_signal)
            res = dec_for(bus)
            used_msgs.add(msg.name)
            dm = res.messages.get(msg.name)
            cal = s.calibration
            kind = KIND_MAP[s.kind]
            meta = {"can_signal": s.source.can_signal, "bus": bus, "frame_id": int(msg.frame_id),
                    "dbc_unit": sig.unit or "", "source": source}
            if dm is None:
                warnings.append(f"{s.name}: no frames of {msg.name} (0x{msg.frame_id:X})"
                                f"{'' if bus is None else f' on bus {bus}'}")
                t = np.zeros(0, np.int64)
                v = np.zeros(0, np.int64 if s.kind == "encoder" else np.float64)
                ok = np.zeros(0, bool)
                rec = t
            else:
                v, ok = dm.signal(sig.name)
                rec = dm.time_ns
                meta["frames"] = int(rec.size)
                meta["frames_missing_signal"] = int((~ok).sum())
                meta["short_frames"] = dm.counts["short_frames"]
                meta["undecodable_mux_frames"] = dm.counts["undecodable_mux_frames"]
                if dm.counts["undecodable_mux_frames"]:
                    warnings.append(f"{s.name}: {dm.counts['undecodable_mux_frames']} frame(s) of {msg.name} with "
                                    f"undecodable multiplexer values {dm.counts['undecodable_mux_values']}")
                if meta["frames_missing_signal"] - dm.counts["undecodable_mux_frames"] > 0 and dm.counts["short_frames"]:
                    warnings.append(f"{s.name}: {dm.counts['short_frames']} frame(s) of {msg.name} shorter than "
                                    f"{msg.length} bytes; {sig.name} missing from them")
            t = rec[ok]
            vals = v[ok]
            if t.size == 0 and salvage is not None:
                if dm is None:
                    why = (f"no frames of {msg.name} (0x{msg.frame_id:X}) on bus {bus}; " + self.absent(msg, report)
                           if bus is not None else f"no frames of {msg.name} (0x{msg.frame_id:X}) in the log")
                else:
                    why = (f"none of the {rec.size} frame(s) of {msg.name} carries {sig.name} "
                           f"({dm.counts['short_frames']} shorter than the {msg.length} bytes of the message, "
                           f"{dm.counts['undecodable_mux_frames']} with undecodable multiplexer values)")
                text = f"{source}: sensor {s.name} ({s.source.can_signal}): {why}"
                if not salvage:
                    raise InputError(text)
                warnings[:] = [w for w in warnings if not w.startswith(f"{s.name}: no frames of")]
                warnings.append(f"{text}; sensor left out (salvage)")
                empty.append(s.name)
                continue
            blocks = None
            # --- sequence counter (dropped frames) and clock
            seq = None
            if raw.get("sequence_signal") and dm is not None:
                qs = _companion_signal(db, rig, s, raw, "sequence_signal", msg)
                qv, qok = dm.signal(qs.name)
                qv = qv[ok].astype(np.int64)
                rng = int(raw.get("sequence_range", 1 << int(qs.length)))
                first = int(raw.get("sequence_first", 0))
                seq, cnt = sequence_numbers(qv, rng, first)
                blocks = seq
                meta["sequence"] = cnt
                if cnt["dropped"]:
                    warnings.append(f"{s.name}: {cnt['dropped']} dropped frame(s) of {msg.name} "
                                    f"(from {raw['sequence_signal']})")
            clock = {"time_source": "receive"}
            if raw.get("time_signal") and dm is not None:
                ts = _companion_signal(db, rig, s, raw, "time_signal", msg)
                tv, _ = dm.signal(ts.name)
                if t.size:
                    t, clock = device_time_ns(tv[ok], ts, t)
            elif seq is not None and raw.get("sync_period_us") and t.size:
                t, clock = sync_time_ns(seq, float(raw["sync_period_us"]) * 1e3, t)
            else:
                jit = receive_jitter_ns(t)
                clock["receive_jitter_ns"] = jit
                if s.kind == "encoder" and t.size > 3:
                    T = float(np.median(np.diff(t))) * 1e-9
                    omega = rig.operating_point.pinion_speed
                    if s.shaft == "gear":
                        zp, zg = rig.gear_pair.teeth
                        omega *= zp / zg
                    sig_t = (jit or 0.0) * 1e-9
                    noise = jitter_acceleration_noise(omega, sig_t, T) if T > 0 else float("nan")
                    clock["jitter_accel_noise_rad_s2"] = noise
                    warnings.append(
                        f"{s.name}: times are the logger's receive times (jitter ≈ {sig_t * 1e6:.1f} µs); "
                        f"a double derivative turns σ_t into σ_φ̈ ≈ √6·Ω·σ_t/T² ≈ {noise:.3g} rad/s² at "
                        f"T = {T * 1e3:.3g} ms — map a device timestamp (time_signal) or a SYNC counter "
                        f"(sequence_signal + sync_period_us)")
            meta["clock"] = clock
            # --- columns
            if s.kind == "encoder":
                unit = (cal.unit or "count")
                if unit in ("deg", "rad"):
                    f = math.pi / 180.0 if unit == "deg" else 1.0
                    cols = {"angle_rad": vals.astype(np.float64) * f}
                    unit_out = "rad"
                else:
                    if vals.dtype.kind == "f":
                        if vals.size and not np.all(np.isfinite(vals) & (vals == np.round(vals))):
                            raise InputError(f"{rig.source}: sensor {s.name}: {s.source.can_signal} is not an integer "
                                             f"count (scaled by the database); give calibration.unit = 'deg' or 'rad'")
                    vals = np.asarray(vals)
                    if vals.size and (vals.dtype == object or vals.dtype == np.uint64 or vals.dtype.kind == "f") \
                            and not (float(np.min(vals)) >= -2.0 ** 63 and float(np.max(vals)) < 2.0 ** 63):
                        raise InputError(f"{rig.source}: sensor {s.name}: {s.source.can_signal} counts reach "
                                         f"{float(np.max(np.abs(vals.astype(np.float64)))):.3g}, beyond int64 "
                                         f"(check the signal's scale and offset in the database)")
                    cols = {"count": vals.astype(np.int64)}
                    unit_out = "count"
                if cal.lines_per_rev:
                    meta["lines_per_rev"] = int(cal.lines_per_rev)
                if cal.counter_range:
                    meta["counter_range"] = int(cal.counter_range)
                meta["shaft"] = s.shaft
            else:
                cols = {"value": np.asarray(vals).astype(np.float64)}
                unit_out = cal.unit or sig.unit or ""
            if t.size > 1:
                med = float(np.median(np.diff(np.sort(t))))
                meta["nominal_rate_hz"] = 1e9 / med if med > 0 else None
            channels.append(RawChannel(name=s.name, kind=kind, time_ns=np.asarray(t, np.int64), columns=cols,
                                       unit=unit_out, meta=meta, blocks=blocks))
        if empty:
            stats["sensors_without_data"] = empty
            if not channels:
                raise InputError(f"{source}: none of the {len(can_sensors)} CAN sensor(s) has data in the log "
                                 f"({', '.join(empty)}); nothing recovered")
        if not decoded and db is not None:
            dec_for(None)
        unknown: dict[str, int] = {}
        per_msg: dict = {}
        for bus, res in decoded.items():
            for k, c in res.unknown.items():
                unknown[k] = unknown.get(k, 0) + int(c)
            for name, dm in res.messages.items():
                per_msg[name] = dict(dm.counts)
                if name not in used_msgs:
                    unknown[f"{name} (unmapped)"] = unknown.get(f"{name} (unmapped)", 0) + int(dm.counts["frames"])
        stats["messages"] = per_msg
        if decoded:
            stats["decode"] = {str(b): r.stats for b, r in decoded.items()}
        top = sorted(((k, v) for k, v in unknown.items() if "(unmapped)" not in k), key=lambda kv: -kv[1])[:10]
        stats["unknown_ids_most_frequent"] = top
        if top:
            n = sum(v for k, v in unknown.items() if "(unmapped)" not in k)
            warnings.append(f"{Path(source).name}: {n} frame(s) with identifiers not in the databases; most frequent: "
                            + ", ".join(f"{k} ×{v}" for k, v in top[:5]))
        return ReadResult(channels, rig_toml=rig_toml, warnings=warnings, unknown=unknown, stats=stats)


def channels_from_frames(frames: FrameArrays, rig, report: dict, *, rig_dir: Path | None = None,
                         source: str = "", rig_toml: str | None = None,
                         db: CanDatabase | None = None, salvage: bool | None = None) -> ReadResult:
    """Decode the rig's CAN sensors from ``frames`` into a :class:`ReadResult`.

    Parameters
    ----------
    frames, report : from :func:`rigpipe.io.can.readers.read_frames` (or the MCAP CAN reader).
    rig : :class:`rigpipe.rig.Rig` (or None: frames are only counted).
    db : databases, default the rig's ``[can] databases``.
    salvage : a sensor whose message has no frame with the signal (none on its bus, or
        all too short) is an InputError naming the sensor, the message, the bus and
        where the frames are instead; with ``True`` a warning (the sensor is left out,
        counted in ``stats["sensors_without_data"]``), and an InputError only when no
        CAN sensor has data at all. ``None`` (CAN inside MCAP, where the MCAP reader
        decides): a warning and a channel of 0 samples, as before.

    Returns
    -------
    ReadResult — ``unknown`` counts frames per unknown identifier (the most
    frequent are also listed in a warning), ``stats`` carries the reader
    report, bus load and error frames per bus, decode counts per message, and
    per-sensor clock details.
    """
    stream = CanDecodeStream(rig, rig_dir=rig_dir, db=db, report=report)
    stream.feed(frames)
    return stream.channels(report, source=source, rig_toml=rig_toml, salvage=salvage)
