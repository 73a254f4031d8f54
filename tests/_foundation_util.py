"""Helpers for the foundation tests: small recordings and byte-level damage."""
from __future__ import annotations

import importlib.util
import struct
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def demo_module():
    spec = importlib.util.spec_from_file_location("make_demo_recording", ROOT / "scripts" / "make_demo_recording.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def small_demo(path: Path, duration: float = 0.02, encoding: str = "protobuf", compression: str = "zstd",
               rig_toml: str | None = "demo", counter_start_s: float = 0.01, **kw) -> Path:
    mod = demo_module()
    return mod.write_demo(path, duration, encoding, compression,
                          rig_toml=mod.RIG_TOML if rig_toml == "demo" else rig_toml, counter_start_s=counter_start_s,
                          **kw)


def chunks(path: Path) -> list[tuple[int, int, int]]:
    """(record offset, body start, body end) of each top-level chunk record."""
    from rigpipe.io import mcap_records as R

    with R.McapFile(path) as mf:
        return [(a - 9, a, b) for op, a, b in mf.iter_records() if op == R.OP_CHUNK]


def chunk_fields(path: Path, k: int = 0) -> dict:
    """Byte offsets of the header fields and records of chunk k."""
    off, a, b = chunks(path)[k]
    data = path.read_bytes()
    comp_len = struct.unpack_from("<I", data, a + 28)[0]
    rec_len_at = a + 32 + comp_len
    return {"offset": off, "usize_at": a + 16, "crc_at": a + 24, "records_at": rec_len_at + 8,
            "records_len": struct.unpack_from("<Q", data, rec_len_at)[0]}


def patch(path: Path, out: Path, at: int, new: bytes) -> Path:
    b = bytearray(path.read_bytes())
    b[at:at + len(new)] = new
    out.write_bytes(bytes(b))
    return out


def run_cli(*args: str, cwd: Path | None = None) -> subprocess.CompletedProcess:
    """Run the real ``rigpipe`` entry point in a subprocess (exit code, stdout, stderr)."""
    return subprocess.run([sys.executable, "-c", "import sys; from rigpipe.cli.main import main; sys.exit(main())",
                           *args], capture_output=True, text=True, cwd=cwd or ROOT, timeout=120)


#: a realistic device clock origin (Unix epoch ns, 2023-11-14): rig DAQs and CAN loggers stamp
#: in epoch ns, where a float64 of seconds resolves only 2⁻²² s ≈ 238 ns (issue 11 §1)
EPOCH_NS = 1_700_000_000_123_456_789


#: sensors of :func:`messy_rig`: an edge encoder with a 24-bit counter (rolls over every 0.42 s at
#: 40 MHz) and an accelerometer with saturation limits
MESSY_SENSORS = """\
[[sensors]]
name = "enc_pinion"
kind = "encoder"
shaft = "pinion"
topic = "/enc"
calibration = { lines_per_rev = 18000, counter_clock_hz = 40e6, counter_bits = 24 }

[[sensors]]
name = "acc_loa"
kind = "accelerometer"
topic = "/acc"
calibration = { unit = "V", sensitivity_mV_per_g = 100.0, saturation = [-5.0, 5.0] }
"""


def messy_rig(window_s: float | None = None) -> str:
    """The demo rig's gear pair and operating point, ``[recording] reorder_window_s`` when given, MESSY_SENSORS."""
    head = demo_module().RIG_TOML.split("[[sensors]]")[0]
    window = "" if window_s is None else f"[recording]\nreorder_window_s = {window_s}\n\n"
    return head + window + MESSY_SENSORS


def messy_recording(path: Path, seconds: float = 1.0, edge_rate: float = 173_311.0, acc_rate: float = 25_600.0,
                    block: int = 2048, skip=(), dup=(), swap=(), late=None, acc_skip=(), acc_dup=(),
                    acc_nan=(), acc_sat=(), t0_ns: int = EPOCH_NS, chunk_size: int = 1 << 16,
                    window_s: float | None = None) -> dict:
    """A recording written block by block (bounded memory, any length) with what a rig does wrong,
    and the truth of it computed from the plan (not by the store's code).

    Encoder ``/enc``: edges at ``edge_rate`` (speed wobbling 1 %), 40 MHz ticks of a 24-bit counter
    starting 1000 ticks before a rollover, in blocks of ``block`` edges; block numbers in ``skip``
    are dropped, ``dup`` written twice in a row, ``swap`` exchanged with the next one, ``late``
    moved to the end of the file. Accelerometer ``/acc`` at ``acc_rate``: blocks ``acc_skip``
    dropped, ``acc_dup`` repeated; sample indices ``acc_nan`` NaN, ``acc_sat`` at 6 V (limit 5 V).
    Device times are epoch ns from ``t0_ns``.
    """
    from rigpipe.io.mcap_writer import RecordingWriter

    import numpy as np

    R, clk = 1 << 24, 40e6
    n_blocks = int(seconds * edge_rate) // block
    start = R - 1000

    def ticks_of(k):                                   # unwrapped ticks of block k
        i = np.arange(k * block, (k + 1) * block, dtype=np.float64)
        t = i / edge_rate + 0.01 / (2 * np.pi * 7.0) * np.sin(2 * np.pi * 7.0 * i / edge_rate)
        return np.floor(t * clk).astype(np.int64) + start

    order = [k for k in range(n_blocks) if k not in set(skip)]
    for k in swap:
        a = order.index(k)
        order[a], order[a + 1] = order[a + 1], order[a]
    for k in dup:
        order.insert(order.index(k) + 1, k)
    if late is not None:
        order.remove(late)
        order.append(late)
    n_acc = int(seconds * acc_rate)
    acc_block = 1024
    acc_order = [k for k in range(-(-n_acc // acc_block)) if k not in set(acc_skip)]
    for k in acc_dup:
        acc_order.insert(acc_order.index(k) + 1, k)
    nan_i, sat_i = set(acc_nan), set(acc_sat)

    def acc_values(k):
        i = np.arange(k * acc_block, min(n_acc, (k + 1) * acc_block))
        v = 0.3 * np.sin(2 * np.pi * 313.7 * i / acc_rate)
        for j in i:
            if int(j) in nan_i:
                v[j - i[0]] = np.nan
            if int(j) in sat_i:
                v[j - i[0]] = 6.0
        return v

    def t_of(tick):
        return t0_ns + int(round((int(tick) - start) * 1e9 / clk))

    kept_first, kept_last = None, None
    with RecordingWriter(path, messy_rig(window_s), compression="zstd", chunk_size=chunk_size) as w:
        ai = 0
        for k in order:
            tk = ticks_of(k)
            t_first = t_of(tk[0])
            while ai < len(acc_order) and t0_ns + acc_order[ai] * acc_block * 1e9 / acc_rate < t_first:
                a = acc_order[ai]
                w.sampled_block("/acc", t0_ns + int(round(a * acc_block * 1e9 / acc_rate)), acc_rate,
                                acc_values(a), "V", a, "<f8")
                ai += 1
            w.edge_block("/enc", t_first, clk, np.mod(tk, R), k * block, k, R)
        for a in acc_order[ai:]:
            w.sampled_block("/acc", t0_ns + int(round(a * acc_block * 1e9 / acc_rate)), acc_rate,
                            acc_values(a), "V", a, "<f8")
    kept = sorted(set(order))
    kept_first, kept_last = ticks_of(kept[0])[0], ticks_of(kept[-1])[-1]
    inner = [k for k in skip if 0 < k < n_blocks - 1]
    acc_kept = sorted(set(acc_order))
    acc_idx = [j for a in acc_kept for j in range(a * acc_block, min(n_acc, (a + 1) * acc_block))]
    return {
        "enc_pinion": {"samples_in": block * len(order), "samples": block * len(kept),
                       "duplicates_removed": block * len(dup), "out_of_order_fixed": len(dup) + len(swap)
                       + (late is not None), "blocks": len(order), "dropped_blocks": len(inner),
                       "repeated_blocks": len(dup), "missing_edges": block * len(inner), "gaps": len(inner),
                       "rollovers_unwrapped": int(kept_last // R - kept_first // R),
                       "t_start_ns": t_of(kept_first), "t_end_ns": t_of(kept_last)},
        "acc_loa": {"samples_in": sum(min(n_acc, (a + 1) * acc_block) - a * acc_block for a in acc_order),
                    "samples": len(acc_idx), "dropped_blocks": len([a for a in acc_skip if 0 < a < len(acc_kept)]),
                    "repeated_blocks": len(acc_dup), "gaps": len([a for a in acc_skip if 0 < a]),
                    "nan_flagged": len(nan_i & set(acc_idx)), "saturated_flagged": len(sat_i & set(acc_idx)),
                    "t_start_ns": t0_ns + int(round(acc_idx[0] * 1e9 / acc_rate))},
        "late_first_ns": None if late is None else t_of(ticks_of(late)[0]),
        "t_end_ns": t_of(kept_last),
    }
