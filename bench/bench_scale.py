"""Scale (issue 13): peak memory and wall time of ``rigpipe ingest`` on long recordings.

The recording is the seed-003 bench layout of ``bench/bench_ingest.py`` (two 18,000-line
encoders at 1000 rpm on a 40 MHz counter, ~1.04 M edges/s in all with the three 51.2 kHz
accelerometers' samples, protobuf blocks of 64 KB in zstd chunks), stamped on a realistic
epoch device clock and generated *one second at a time* (:func:`generate`), block by block
through :class:`rigpipe.io.mcap_writer.RecordingWriter`, so the generator's memory is flat
whatever the duration.

Parts (each measurement in its own interpreter, peak RSS from ``getrusage``):

``--ingest``   ``rigpipe ingest`` (store + derive + Rerun, default settings) for each of
               ``--minutes`` (default 1 4 16), with the library-bound floor measured in the same
               run on the same file: ``mcap`` reader with CRCs -> protobuf parse ->
               ``np.frombuffer`` -> Parquet row groups through one writer per topic, streaming (:func:`w_floor`);
               printed: wall, peak RSS, store and ``.rrd`` size against the input, ratio to the floor.
               Targets (issue 13): peak RSS <= 1.5 GB, flat; wall <= 2.5x the floor.
``--hour``     ingest + derive of one hour (``--minutes 60`` alone means the same): time, peak
               memory, input and ``.rrd`` size.

``python bench/bench_scale.py`` runs ``--ingest`` for 1, 4 and 16 minutes. Options:
``--minutes 1 4`` (any list), ``--floor-only``, ``--keep DIR`` (keep the inputs and stores),
``--rigpipe DIR`` (measure another checkout: the "before" of a change), ``--max-rss-gb N``
(a worker above N GB is killed and reported as such: a whole-array ingest of 16 minutes would
otherwise take the shared machine down).
"""
from __future__ import annotations

import argparse
import json
import math
import os
import resource
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent
if str(ROOT) not in sys.path:
    sys.path.append(str(ROOT))            # after PYTHONPATH: the workers import the checkout they are given
sys.path.insert(0, str(HERE))

_path = list(sys.path)
from bench_ingest import RIG  # noqa: E402  (the seed-003 bench layout: one definition)

sys.path[:] = _path                       # bench_ingest puts its checkout first; --rigpipe must win

#: device clock of the recording's first sample (a realistic epoch, as rig DAQs stamp)
ORIGIN_NS = 1_700_000_000_123_456_789
SPEED_RPM = 1000.0
LINES = 18000
ACC_RATE_HZ = 51200.0
COUNTER_HZ = 40e6
BLOCK_BYTES = 1 << 16
#: rows per Parquet row group of the floor's streaming writers
ROW_GROUP_ROWS = 1 << 20


def rig_text(speed_rpm: float = SPEED_RPM, lines: int = LINES) -> str:
    """The bench layout's rig description, at another speed or line count (tests use a slow one)."""
    return (RIG.replace("pinion_speed_rpm = 1000.0", f"pinion_speed_rpm = {float(speed_rpm)!r}")
            .replace("lines_per_rev = 18000", f"lines_per_rev = {int(lines)}"))


def generate(path: Path, seconds: float, *, speed_rpm: float = SPEED_RPM, lines: int = LINES,
             acc_rate_hz: float = ACC_RATE_HZ, origin_ns: int = ORIGIN_NS, slice_s: float = 1.0) -> int:
    """Write ``seconds`` of the bench layout to ``path``, ``slice_s`` at a time (flat memory);
    returns the file size. Edges: a shaft at ``speed_rpm`` with a 2 µs, 783.3 Hz wobble (so the
    ticks vary), the counter wrapping at 2^32; accelerometers: 0.1 V at 783.3 Hz + 10 mV noise."""
    from rigpipe.io.mcap_writer import RecordingWriter

    rng = np.random.default_rng(0)
    w_rad = speed_rpm * 2 * math.pi / 60
    edge_rate = lines * w_rad / (2 * math.pi)                   # edges/s per shaft
    n_edges = int(seconds * edge_rate)
    n_acc = int(seconds * acc_rate_hz)
    tick0 = (1 << 32) - 10**8                                   # rolls over within the first seconds
    per_edge = BLOCK_BYTES // 4
    per_acc = BLOCK_BYTES // 4
    seq = {}
    with RecordingWriter(path, rig_text(speed_rpm, lines), encoding="protobuf", compression="zstd",
                         chunk_size=4 << 20) as w:
        s = 0.0
        while s < seconds:
            e = min(s + slice_s, seconds)
            k0, k1 = int(math.ceil(s * edge_rate)), min(int(math.ceil(e * edge_rate)), n_edges)
            for j, shaft in enumerate(("pinion", "gear")):
                t = np.arange(k0, k1) * (2 * math.pi / lines / w_rad)
                t += 2e-6 * np.sin(2 * math.pi * 783.3 * t + j)
                ticks = np.floor(t * COUNTER_HZ).astype(np.int64) + tick0
                topic = f"/enc/{shaft}"
                for i in range(0, ticks.size, per_edge):
                    seg = ticks[i:i + per_edge]
                    t_first = origin_ns + int(round((int(seg[0]) - tick0) * 1e9 / COUNTER_HZ))
                    b = seq.get(topic, 0)
                    w.edge_block(topic, t_first, COUNTER_HZ, np.mod(seg, 1 << 32), k0 + i, b, 1 << 32)
                    seq[topic] = b + 1
            a0, a1 = int(math.ceil(s * acc_rate_hz)), min(int(math.ceil(e * acc_rate_hz)), n_acc)
            for i in range(3):
                n = np.arange(a0, a1)
                v = (0.1 * np.sin(2 * math.pi * 783.3 * n / acc_rate_hz)
                     + 0.01 * rng.standard_normal(n.size)).astype(np.float32)
                topic = f"/acc/{i}"
                for q in range(0, v.size, per_acc):
                    b = seq.get(topic, 0)
                    w.sampled_block(topic, origin_ns + int(round((a0 + q) * 1e9 / acc_rate_hz)), acc_rate_hz,
                                    v[q:q + per_acc], "V", b)
                    seq[topic] = b + 1
            s = e
    return path.stat().st_size


# --------------------------------------------------------------------------- workers (own interpreter each)
def w_generate(path: str, out: str, seconds: str) -> dict:
    t0 = time.perf_counter()
    size = generate(Path(path), float(seconds))
    return {"seconds": time.perf_counter() - t0, "size_bytes": size}


def w_floor(path: str, out: str, seconds: str) -> dict:
    """The library-bound floor: mcap reader (CRCs) -> protobuf parse -> np.frombuffer -> Parquet
    row groups of :data:`ROW_GROUP_ROWS` through one writer per topic, streaming (memory: one
    pending row group per topic)."""
    import pyarrow as pa
    import pyarrow.parquet as pq
    from mcap.reader import make_reader

    from rigpipe.io import blocks

    cls = {blocks.SAMPLED: blocks.message_class(blocks.SAMPLED), blocks.EDGES: blocks.message_class(blocks.EDGES)}
    os.makedirs(out, exist_ok=True)
    writers: dict[str, pq.ParquetWriter] = {}
    pending: dict[str, list] = {}

    def flush(topic, key):
        parts = pending.pop(topic)
        tab = pa.table({key: np.concatenate(parts)})
        wr = writers.get(topic)
        if wr is None:
            wr = writers[topic] = pq.ParquetWriter(os.path.join(out, topic.strip("/").replace("/", "_") + ".parquet"),
                                                   tab.schema)
        wr.write_table(tab)

    keys: dict[str, str] = {}
    rows: dict[str, int] = {}
    t0 = time.perf_counter()
    with open(path, "rb") as f:
        for schema, channel, message in make_reader(f, validate_crcs=True).iter_messages():
            m = cls[schema.name].FromString(message.data)
            if schema.name == blocks.EDGES:
                arr, key = np.frombuffer(m.ticks, "<u4"), "tick"
            else:
                arr, key = np.frombuffer(m.values, "<f4"), "value"
            pending.setdefault(channel.topic, []).append(arr)
            keys[channel.topic] = key
            rows[channel.topic] = rows.get(channel.topic, 0) + arr.size
            if rows[channel.topic] >= ROW_GROUP_ROWS:
                flush(channel.topic, key)
                rows[channel.topic] = 0
    for topic in list(pending):
        flush(topic, keys[topic])
    for wr in writers.values():
        wr.close()
    return {"seconds": time.perf_counter() - t0}


def w_ingest(path: str, out: str, seconds: str) -> dict:
    """``rigpipe ingest`` with its default settings (store + derive + recording.rrd), timed from
    the call (imports first, as for the floor)."""
    import pyarrow.parquet  # noqa: F401
    import rerun  # noqa: F401

    import rigpipe
    import rigpipe.derive  # noqa: F401
    import rigpipe.viz.rerun_log  # noqa: F401

    t0 = time.perf_counter()
    st = rigpipe.ingest(path, out=out, force=True)
    dt = time.perf_counter() - t0
    sizes = {p.name: p.stat().st_size for p in Path(out).rglob("*") if p.is_file()}
    d = st.manifest.get("derived") or {}
    return {"seconds": dt, "store_bytes": sum(sizes.values()), "rrd_bytes": sizes.get("recording.rrd", 0),
            "derive_error": d.get("error"), "rrd": st.manifest.get("rrd"), "rigpipe": rigpipe.__file__}


def w_baseline(path: str, out: str, seconds: str) -> dict:
    import pyarrow.parquet  # noqa: F401
    import rerun  # noqa: F401

    import rigpipe.derive  # noqa: F401
    import rigpipe.viz.rerun_log  # noqa: F401
    return {}


WORKERS = {"generate": w_generate, "floor": w_floor, "ingest": w_ingest, "baseline": w_baseline}


def _worker(mode: str, path: str, out: str, seconds: str) -> None:
    r = WORKERS[mode](path, out, seconds)
    r["maxrss_bytes"] = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024
    print(json.dumps(r, default=str))


#: rigpipe checkout the workers import (``--rigpipe``; default: this one)
RIGPIPE_ROOT = [ROOT]
#: a worker whose RSS passes this is killed (``--max-rss-gb``): the machine is shared
MAX_RSS = [16e9]


def _rss(pid: int) -> int:
    try:
        with open(f"/proc/{pid}/status") as f:
            for line in f:
                if line.startswith("VmRSS:"):
                    return int(line.split()[1]) * 1024
    except OSError:
        pass
    return 0


def run(mode: str, path: Path, out: Path, seconds: float = 0.0) -> dict:
    """One worker in its own interpreter; killed (and reported) when its RSS passes :data:`MAX_RSS`."""
    env = dict(os.environ)
    root = str(RIGPIPE_ROOT[0])
    env["PYTHONPATH"] = root + (os.pathsep + env["PYTHONPATH"] if env.get("PYTHONPATH") else "")
    t0 = time.perf_counter()
    with tempfile.TemporaryFile("w+") as so, tempfile.TemporaryFile("w+") as se:
        p = subprocess.Popen([sys.executable, __file__, "--worker", mode, str(path), str(out), repr(seconds)],
                             stdout=so, stderr=se, text=True, cwd=root, env=env)
        killed = 0
        while p.poll() is None:
            r = _rss(p.pid)
            if r > MAX_RSS[0]:
                killed = r
                p.kill()
                p.wait()
                break
            time.sleep(0.25)
        so.seek(0)
        se.seek(0)
        out_text, err_text = so.read(), se.read()
    if killed:
        return {"killed_rss": killed, "seconds": time.perf_counter() - t0, "maxrss_bytes": killed}
    if p.returncode:
        raise SystemExit(f"{mode} failed:\n{err_text[-4000:]}")
    r = json.loads(out_text.strip().splitlines()[-1])
    r["process_seconds"] = time.perf_counter() - t0
    return r


def _mb(b) -> str:
    return f"{b / 1e6:,.0f} MB" if b >= 1e6 else f"{b / 1e3:,.1f} kB"


def bench(minutes: list[float], workdir: Path, *, floor_only: bool = False, keep: bool = False) -> list[dict]:
    """Generate, floor and ingest each duration in ``minutes``; print a table; the rows."""
    rows = []
    base = run("baseline", workdir / "none", workdir / "none")
    print(f"interpreter + imports: {_mb(base['maxrss_bytes'])} RSS", flush=True)
    for mins in minutes:
        sec = mins * 60
        rec = workdir / f"scale_{mins:g}min.mcap"
        g = run("generate", rec, workdir / "x", sec)
        print(f"{mins:g} min: generated {_mb(g['size_bytes'])} in {g['seconds']:.1f} s "
              f"(generator peak RSS {_mb(g['maxrss_bytes'])})", flush=True)
        fl = run("floor", rec, workdir / f"floor_{mins:g}")
        shutil.rmtree(workdir / f"floor_{mins:g}", ignore_errors=True)
        row = {"minutes": mins, "input_bytes": g["size_bytes"], "floor_s": fl["seconds"],
               "floor_rss": fl["maxrss_bytes"], "generator_rss": g["maxrss_bytes"]}
        print(f"  floor: {fl['seconds']:.1f} s, peak RSS {_mb(fl['maxrss_bytes'])}", flush=True)
        if not floor_only:
            out = workdir / f"scale_{mins:g}min.rigpipe"
            ing = run("ingest", rec, out)
            if "killed_rss" in ing:
                print(f"  ingest: killed after {ing['seconds']:.0f} s at {_mb(ing['killed_rss'])} RSS "
                      f"(--max-rss-gb {MAX_RSS[0] / 1e9:g})", flush=True)
                row.update(ingest_killed=ing["killed_rss"])
                rows.append(row)
                shutil.rmtree(out, ignore_errors=True)
                if not keep:
                    rec.unlink(missing_ok=True)
                continue
            print(f"  ({ing['rigpipe']})", flush=True)
            row.update(ingest_s=ing["seconds"], ingest_rss=ing["maxrss_bytes"], store_bytes=ing["store_bytes"],
                       rrd_bytes=ing["rrd_bytes"], derive_error=ing["derive_error"], rrd=ing["rrd"])
            print(f"  ingest: {ing['seconds']:.1f} s ({ing['seconds'] / fl['seconds']:.2f}x the floor), peak RSS "
                  f"{_mb(ing['maxrss_bytes'])}, store {_mb(ing['store_bytes'])}, recording.rrd "
                  f"{_mb(ing['rrd_bytes'])} ({ing['rrd_bytes'] / g['size_bytes']:.2f}x the input)"
                  + (f"; derive skipped: {ing['derive_error']}" if ing["derive_error"] else ""), flush=True)
            if not keep:
                shutil.rmtree(out, ignore_errors=True)
        if not keep:
            rec.unlink(missing_ok=True)
        rows.append(row)
    print(f"\n{'minutes':>7} {'input':>9} {'floor s':>8} {'ingest s':>9} {'ratio':>6} {'peak RSS':>9} "
          f"{'rrd':>9} {'rrd/in':>6}")
    for r in rows:
        if "ingest_killed" in r:
            print(f"{r['minutes']:>7g} {_mb(r['input_bytes']):>9} {r['floor_s']:>8.1f} {'killed':>9} {'':>6} "
                  f"{'>' + _mb(r['ingest_killed']):>9}")
        elif "ingest_s" in r:
            print(f"{r['minutes']:>7g} {_mb(r['input_bytes']):>9} {r['floor_s']:>8.1f} {r['ingest_s']:>9.1f} "
                  f"{r['ingest_s'] / r['floor_s']:>6.2f} {_mb(r['ingest_rss']):>9} {_mb(r['rrd_bytes']):>9} "
                  f"{r['rrd_bytes'] / r['input_bytes']:>6.2f}")
        else:
            print(f"{r['minutes']:>7g} {_mb(r['input_bytes']):>9} {r['floor_s']:>8.1f}")
    if any("ingest_s" in r or "ingest_killed" in r for r in rows):
        print("targets (issue 13): peak RSS <= 1.5 GB and flat; ingest <= 2.5x the floor; rrd <= 0.5x the input")
    return rows


def targets_met(rows: list[dict]) -> bool:
    """Issue 13's targets for the rows with an ingest: RSS <= 1.5 GB, <= 2.5x the floor, rrd <= 0.5x."""
    ok = True
    for r in rows:
        if "ingest_killed" in r:
            ok = False
        elif "ingest_s" in r:
            ok &= (r["ingest_rss"] <= 1.5e9 and r["ingest_s"] <= 2.5 * r["floor_s"]
                   and r["rrd_bytes"] <= 0.5 * r["input_bytes"])
    return ok


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--minutes", type=float, nargs="+", default=None,
                    help="durations to measure (default 1 4 16; 60 alone: the one-hour run)")
    ap.add_argument("--ingest", action="store_true", help="floor + ingest for --minutes (the default part)")
    ap.add_argument("--hour", action="store_true", help="one hour: ingest + derive, time, peak memory, sizes")
    ap.add_argument("--floor-only", action="store_true", help="only generate and measure the floor")
    ap.add_argument("--keep", metavar="DIR", type=Path, default=None, help="work in DIR and keep the files")
    ap.add_argument("--rigpipe", metavar="DIR", type=Path, default=ROOT,
                    help="the rigpipe checkout to measure (e.g. another branch's worktree; default this one)")
    ap.add_argument("--max-rss-gb", type=float, default=16.0,
                    help="kill a worker whose RSS passes this (default 16; the machine is shared)")
    ap.add_argument("--tiny", action="store_true",
                    help="exit 0 whatever the figures (the test suite's check that the script runs)")
    ap.add_argument("--worker", nargs=4, help=argparse.SUPPRESS)
    a = ap.parse_args(argv)
    if a.worker:
        _worker(*a.worker)
        return 0
    RIGPIPE_ROOT[0] = a.rigpipe.resolve()
    MAX_RSS[0] = a.max_rss_gb * 1e9
    print(f"rigpipe from {RIGPIPE_ROOT[0]}", flush=True)
    minutes = [60.0] if a.hour else (a.minutes or [1.0, 4.0, 16.0])
    if a.keep is not None:
        a.keep.mkdir(parents=True, exist_ok=True)
        rows = bench(minutes, a.keep, floor_only=a.floor_only, keep=True)
    else:
        with tempfile.TemporaryDirectory(prefix="bench_scale_") as d:
            rows = bench(minutes, Path(d), floor_only=a.floor_only)
    return 0 if a.tiny or targets_met(rows) else 1


if __name__ == "__main__":
    sys.exit(main())
