"""Bounded decompression of CAN logs: gzip streams and BLF zlib containers.

Shared by the text readers (:mod:`rigpipe.io.can.readers`) and the BLF reader
(:mod:`rigpipe.io.can.blf`): every input gets a budget of inflated bytes
(:func:`inflate_limit`), so a decompression bomb is an InputError at the bound,
not an exhausted machine.
"""
from __future__ import annotations

import gzip
import io
import zlib
from pathlib import Path

from rigpipe.errors import InputError

#: Decompression bound: a ``.gz`` log, and the zlib containers of a BLF, may inflate to at most
#: ``max(INFLATE_FLOOR, MAX_INFLATE_RATIO × bytes on disk)`` bytes in all, checked while streaming.
#: Real CAN logs compress 3–10× (text with gzip, BLF containers with zlib); a frame read costs
#: ≈ 300 bytes of memory per 20–50 bytes of log, so 20× keeps a 1 MB input well under 256 MiB.
MAX_INFLATE_RATIO = 20
INFLATE_FLOOR = 16 << 20
#: Largest uncompressed size one BLF container may declare (writers use 128 KiB).
MAX_BLF_CONTAINER = 64 << 20


def inflate_limit(compressed_bytes: int) -> int:
    """Most bytes a compressed CAN log of ``compressed_bytes`` may inflate to (see MAX_INFLATE_RATIO)."""
    return max(INFLATE_FLOOR, MAX_INFLATE_RATIO * int(compressed_bytes))


class _Budget:
    """Bytes inflated so far from one input, against :func:`inflate_limit` of its size on disk."""

    def __init__(self, path: Path, disk_bytes: int):
        self.path, self.disk, self.limit, self.used = path, int(disk_bytes), inflate_limit(disk_bytes), 0

    def take(self, n: int, what: str) -> None:
        self.used += n
        if self.used > self.limit:
            raise InputError(f"{self.path}: {what} inflates beyond {self.limit:,} bytes "
                             f"(max({INFLATE_FLOOR >> 20} MiB, {MAX_INFLATE_RATIO} × the {self.disk:,} "
                             f"bytes on disk)); refused as a decompression bomb")


class _BoundedGzip(io.RawIOBase):
    """A gzip stream that stops with an InputError once it has produced more than the budget allows."""

    def __init__(self, raw, budget: _Budget):
        self._gz = gzip.GzipFile(fileobj=raw)
        self._budget = budget
        self.broken: str | None = None     # why the stream ended early (after the bytes before it were read)

    def readable(self) -> bool:
        return True

    def readinto(self, b) -> int:
        if self.broken is not None:
            raise _GzipBroken(self.broken)
        try:
            # small reads: a stream that breaks loses at most the last 8 KiB decoded before the break
            n = self._gz.readinto(memoryview(b)[:8192])
        except (OSError, EOFError, zlib.error) as exc:
            # end of data for this read, so that a buffered reader hands out what came before;
            # the next read raises
            self.broken = str(exc) or type(exc).__name__
            return 0
        self._budget.take(n, "the gzip stream")
        return n

    @staticmethod
    def check(stream) -> None:
        """Raise _GzipBroken if ``stream`` (or what it wraps) is a broken gzip stream at its end."""
        raw = getattr(stream, "raw", stream)
        if isinstance(raw, _BoundedGzip) and raw.broken is not None:
            raise _GzipBroken(raw.broken)

    def close(self) -> None:
        self._gz.close()
        super().close()


class _GzipBroken(Exception):
    """The gzip stream is cut or corrupt (python-can's readers see it as an error while iterating)."""
