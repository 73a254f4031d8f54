"""CAN frames as columns: :class:`FrameArrays`.

Every CAN reader (ASC, BLF, TRC, candump, CSV, MF4, CAN inside MCAP) produces
one ``FrameArrays``; the decoder (:mod:`rigpipe.io.can.decode`) works on it
without touching a single ``can.Message`` again.

Conventions
-----------
* ``time_ns`` is int64 ns since the Unix epoch (or since the file start when
  the file carries no absolute start; ``FrameArrays.absolute`` says which).
  Float64 epoch seconds have a resolution of 2**-22 s ≈ 238 ns near 2026,
  so times are never carried as float epoch seconds.
* ``channel`` is 1-based everywhere (``0`` = unknown). python-can numbers
  channels differently per format (BLF, ASC and the MF4 files its own writer
  makes are read 0-based, TRC and other MF4 as stored, candump as interface
  names; a python-can CSV has none: bus 1), so readers normalise on the way in.
* ``data`` is an ``(n, 64)`` uint8 array, zero beyond ``length[i]`` bytes.
  ``dlc`` is the payload length the frame *announced* in bytes (CAN FD DLC
  codes already mapped to 0..64), ``length`` the bytes actually present.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Iterable

import numpy as np

MAX_DATA = 64

# CAN FD DLC code -> payload length (ISO 11898-1:2015 Table 5)
FD_DLC_TO_LEN = np.array([0, 1, 2, 3, 4, 5, 6, 7, 8, 12, 16, 20, 24, 32, 48, 64], dtype=np.uint8)


@dataclass
class FrameArrays:
    """Columnar CAN frames (see module docstring for conventions)."""

    time_ns: np.ndarray                 # int64 (n,)
    arbitration_id: np.ndarray          # uint32 (n,)
    is_extended: np.ndarray             # bool (n,)
    is_fd: np.ndarray                   # bool (n,)
    is_remote: np.ndarray               # bool (n,)
    is_error: np.ndarray                # bool (n,)
    dlc: np.ndarray                     # uint8 (n,) announced payload length in bytes
    length: np.ndarray                  # uint8 (n,) bytes present in data
    data: np.ndarray                    # uint8 (n, 64)
    channel: np.ndarray                 # int16 (n,), 1-based, 0 = unknown
    absolute: bool = True               # time_ns is Unix epoch (else relative to file start)
    meta: dict = field(default_factory=dict)

    def __len__(self) -> int:
        return int(self.time_ns.shape[0])

    @classmethod
    def empty(cls) -> "FrameArrays":
        return cls(
            time_ns=np.zeros(0, np.int64), arbitration_id=np.zeros(0, np.uint32),
            is_extended=np.zeros(0, bool), is_fd=np.zeros(0, bool), is_remote=np.zeros(0, bool),
            is_error=np.zeros(0, bool), dlc=np.zeros(0, np.uint8), length=np.zeros(0, np.uint8),
            data=np.zeros((0, MAX_DATA), np.uint8), channel=np.zeros(0, np.int16),
        )

    def take(self, index) -> "FrameArrays":
        """A subset (boolean mask or integer index), same conventions."""
        return FrameArrays(
            time_ns=self.time_ns[index], arbitration_id=self.arbitration_id[index],
            is_extended=self.is_extended[index], is_fd=self.is_fd[index],
            is_remote=self.is_remote[index], is_error=self.is_error[index],
            dlc=self.dlc[index], length=self.length[index], data=self.data[index],
            channel=self.channel[index], absolute=self.absolute, meta=dict(self.meta),
        )

    @property
    def short(self) -> np.ndarray:
        """Frames whose data is shorter than their DLC (data frames only)."""
        return (self.length < self.dlc) & ~self.is_remote & ~self.is_error

    def sort_by_time(self) -> "FrameArrays":
        order = np.argsort(self.time_ns, kind="stable")
        return self.take(order)

    @staticmethod
    def concatenate(parts: Iterable["FrameArrays"]) -> "FrameArrays":
        parts = [p for p in parts if len(p)]
        if not parts:
            return FrameArrays.empty()
        names = ["time_ns", "arbitration_id", "is_extended", "is_fd", "is_remote", "is_error",
                 "dlc", "length", "data", "channel"]
        kw = {n: np.concatenate([getattr(p, n) for p in parts]) for n in names}
        return FrameArrays(**kw, absolute=all(p.absolute for p in parts), meta=dict(parts[0].meta))


def frame_bits(frames: FrameArrays) -> np.ndarray:
    """Approximate bits on the wire per frame (for bus load).

    Classic CAN data frame: 44 + 8·n bits (standard id) or 64 + 8·n (extended),
    plus worst-case stuff bits ⌊(34 + 8n − 1)/4⌋ (standard) resp. ⌊(54 + 8n − 1)/4⌋
    (extended), and 3 bits interframe space — Davis, Burns, Bril, Lukkien,
    "Controller Area Network (CAN) schedulability analysis", Real-Time Systems 35
    (2007), eq. (1). CAN FD frames are counted with the same formula on their
    payload at the nominal rate (an upper bound: the data phase usually runs
    faster with bit-rate switching). Error frames count 20 bits (6 flag + 6 echo
    + 8 delimiter, ISO 11898-1 §10.4.4).
    """
    n = np.where(frames.is_remote, 0, frames.dlc.astype(np.int64))
    g = np.where(frames.is_extended, 54, 34)
    bits = g + 8 * n + 10 + (g + 8 * n - 1) // 4 + 3
    return np.where(frames.is_error, 20, bits).astype(np.int64)


class BusLoad:
    """Bus load per channel, accumulated over frame batches (:func:`bus_load` of their concatenation)."""

    def __init__(self):
        self.per: dict[int, list] = {}          # channel -> [frames, error, remote, bits, t_min, t_max]

    def add(self, frames: FrameArrays) -> "BusLoad":
        if len(frames) == 0:
            return self
        bits = frame_bits(frames)
        for ch in np.unique(frames.channel):
            m = frames.channel == ch
            t = frames.time_ns[m]
            row = [int(m.sum()), int((frames.is_error & m).sum()), int((frames.is_remote & m).sum()),
                   int(bits[m].sum()), int(t.min()), int(t.max())]
            old = self.per.get(int(ch))
            if old is not None:
                row = [*(a + b for a, b in zip(old[:4], row[:4])), min(old[4], row[4]), max(old[5], row[5])]
            self.per[int(ch)] = row
        return self

    def result(self, bitrate: float = 500_000.0) -> dict:
        out: dict = {}
        for ch in sorted(self.per):
            n, err, rtr, nb, lo, hi = self.per[ch]
            dur = (hi - lo) * 1e-9 if n > 1 else 0.0
            out[ch] = {
                "frames": n,
                "error_frames": err,
                "remote_frames": rtr,
                "duration_s": dur,
                "frames_per_s": (n - 1) / dur if dur > 0 else None,
                "bitrate_assumed": bitrate,
                "bus_load": nb / (bitrate * dur) if dur > 0 else None,
            }
        return out


def bus_load(frames: FrameArrays, bitrate: float = 500_000.0) -> dict:
    """Bus load per channel: fraction of the bit time occupied, frames/s, error frames.

    ``load = Σ bits / (bitrate · duration)`` with bits from :func:`frame_bits`.
    """
    return BusLoad().add(frames).result(bitrate)
