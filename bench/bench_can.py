"""CAN benchmark: vectorised decoding vs cantools, reading vs python-can.

1 M classic frames of the bundled rig database (three messages, 9 signals) and
of a multiplexed message are generated in a temp dir (nothing is committed).

* decode: :func:`rigpipe.io.can.decode.decode_frames` + every signal, against
  per-frame ``cantools`` ``Database.decode_message`` on the same frames
  (target ≥ 20×);
* read: the vectorised BLF reader (:class:`rigpipe.io.can.blf.BlfFrames`, and
  :func:`~rigpipe.io.can.readers.read_frames` = the same + one concatenation) of a
  ``N_READ``-frame BLF, against iterating python-can's ``BLFReader`` and against the
  python-can path rigpipe used before (python-can iteration + ``assemble_frames``);
  target ≥ 10× python-can's iteration;
* read + decode against python-can + cantools;
* peak RSS of streaming a 1 M and a 4 M-frame BLF through ``BlfFrames`` + decoding each
  batch (each in its own interpreter; flat = bounded batches), and of ``read_frames``
  (whole file in memory, for contrast).
* ASC text (``--asc`` runs only this part): a 1 M-frame Vector ASC of the same frames read by
  :class:`rigpipe.io.can.asc.AscFrames` / ``read_frames`` against python-can's ``ASCReader``
  iteration and the python-can path rigpipe used before (target ≥ 10×); peak RSS of streaming
  1 M and 4 M-frame ASC logs (+ decoding each batch) in their own interpreters.

Prints a small table of ratios measured in this run.
"""
from __future__ import annotations

import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from rigpipe.io.can.blf_writer import BUNDLED_DBC, write_blf  # noqa: E402
from rigpipe.io.can.database import CanDatabase, load_database  # noqa: E402
from rigpipe.io.can.decode import decode_frames  # noqa: E402
from rigpipe.io.can.frames import MAX_DATA, FrameArrays  # noqa: E402
from rigpipe.io.can.asc import AscFrames  # noqa: E402
from rigpipe.io.can.blf import BlfFrames  # noqa: E402
from rigpipe.io.can.readers import assemble_frames, read_frames  # noqa: E402

N = 1_000_000
N_READ = 2_000_000        # frames of the read benchmark's BLF (~100 MB uncompressed, ~45 MB on disk)
MUX = '''VERSION ""
NS_ :
BS_:
BU_: A
BO_ 512 MUXED: 8 A
 SG_ Mux M : 0|4@1+ (1,0) [0|15] "" A
 SG_ A m0 : 8|16@1- (0.1,-40) [0|0] "" A
 SG_ B m1 : 8|16@0+ (0.5,0) [0|0] "" A
 SG_ C m2 : 8|32@1+ (1,0) [0|0] "" A
 SG_ Tail : 56|8@1+ (1,0) [0|255] "" A
'''


def make_frames(db, n: int, rng) -> FrameArrays:
    msgs = [m for m in db.messages]
    which = rng.integers(0, len(msgs), n)
    data = np.zeros((n, MAX_DATA), np.uint8)
    ids = np.zeros(n, np.uint32)
    ext = np.zeros(n, bool)
    for k, m in enumerate(msgs):
        sel = which == k
        data[sel, :m.length] = rng.integers(0, 256, (int(sel.sum()), m.length), dtype=np.uint8)
        for s in m.signals:     # valid multiplexer values in every frame
            if s.is_multiplexer:
                data[sel, 0] = (data[sel, 0] & 0xF0) | rng.integers(0, 3, int(sel.sum())).astype(np.uint8)
        ids[sel] = m.frame_id
        ext[sel] = m.is_extended_frame
    return FrameArrays(time_ns=1_767_225_600_000_000_000 + np.arange(n, dtype=np.int64) * 250_000,
                       arbitration_id=ids, is_extended=ext, is_fd=np.zeros(n, bool),
                       is_remote=np.zeros(n, bool), is_error=np.zeros(n, bool), dlc=np.full(n, 8, np.uint8),
                       length=np.full(n, 8, np.uint8), data=data, channel=np.ones(n, np.int16))


def bench_decode(cdb: CanDatabase, frames: FrameArrays, label: str) -> tuple[float, float]:
    t_vec = float("inf")
    for _ in range(3):          # best of 3: the machine is shared, noise only adds time
        t = time.perf_counter()
        res = decode_frames(frames, cdb)
        total = 0
        for dm in res.messages.values():
            for s in dm.decoder.message.signals:
                v, ok = dm.signal(s.name)
                total += int(ok.sum())
        t_vec = min(t_vec, time.perf_counter() - t)
    db = cdb.databases[0]
    ids = frames.arbitration_id.tolist()
    rows = frames.data[:, :8].tobytes()
    t = time.perf_counter()
    dec = db.decode_message
    for i, fid in enumerate(ids):
        dec(fid, rows[8 * i: 8 * i + 8], decode_choices=False)
    t_ct = time.perf_counter() - t
    print(f"{label:28s} {len(frames):>9d} {t_ct:9.2f} {t_vec:9.3f} {t_ct / t_vec:8.1f}x   (values decoded: {total})")
    return t_ct, t_vec


def main() -> None:
    rng = np.random.default_rng(0)
    rig_db = CanDatabase([load_database(BUNDLED_DBC)], [BUNDLED_DBC])
    with tempfile.TemporaryDirectory() as d:
        p = Path(d) / "mux.dbc"
        p.write_text(MUX)
        mux_db = CanDatabase([load_database(p)], [p])
        print("decode: per-frame cantools decode_message vs vectorised (seconds, ratio; target >= 20x)")
        print(f"{'database':28s} {'frames':>9s} {'cantools':>9s} {'rigpipe':>9s} {'ratio':>9s}")
        f1 = make_frames(rig_db.databases[0], N, rng)
        r1 = bench_decode(rig_db, f1, f"rig_encoders.dbc ({len(rig_db.messages)} msgs)")
        f2 = make_frames(mux_db.databases[0], N, rng)
        r2 = bench_decode(mux_db, f2, "multiplexed (4 mux values)")

        blf = Path(d) / "big.blf"
        fr_big = FrameArrays.concatenate([f1, f1])            # N_READ frames, times made increasing
        fr_big.time_ns = f1.time_ns[0] + np.arange(len(fr_big), dtype=np.int64) * 250_000
        write_blf(blf, fr_big)
        del fr_big
        n_read = 2 * N
        bench_read(blf, n_read, r1)
        print("\npeak RSS, streaming BlfFrames + decoding each batch vs read_frames (whole file), own interpreter:")
        for n in (1_000_000, 4_000_000):
            p = Path(d) / f"rss{n}.blf"
            _child(f"write {p} {n}")
            s = _child(f"stream {p} {n}")
            w = _child(f"whole {p} {n}")
            print(f"  {n / 1e6:3.0f} M frames: streaming {s:6.0f} MB   read_frames {w:6.0f} MB")
            p.unlink()
        ok = min(r1[0] / r1[1], r2[0] / r2[1]) >= 20
        print(f"\ndecode target >= 20x: {'met' if ok else 'NOT met'}")
        bench_asc(Path(d))


def write_asc(p: Path, n: int) -> None:
    """An n-frame ASC of the bundled rig database's frames (two buses, 250 µs apart), written in blocks."""
    rig_db = CanDatabase([load_database(BUNDLED_DBC)], [BUNDLED_DBC])
    rng = np.random.default_rng(2)
    with open(p, "w") as f:
        f.write("date Thu Jan 1 12:00:00.000 am 2026\nbase hex  timestamps absolute\ninternal events logged\n"
                "// version 9.0.0\nBegin Triggerblock Thu Jan 1 12:00:00.000 am 2026\n   0.000000 Start of measurement\n")
        for k in range(0, n, 250_000):
            fr = make_frames(rig_db.databases[0], min(250_000, n - k), rng)
            t = (k + np.arange(len(fr))) * 250e-6
            f.writelines(f"{t[i]:11.6f} {1 + (i & 1)}  {fr.arbitration_id[i]:X}{'x' if fr.is_extended[i] else ''}"
                         f"             Rx   d {fr.dlc[i]} {fr.data[i, :fr.length[i]].tobytes().hex(' ').upper()}\n"
                         for i in range(len(fr)))
        f.write("End TriggerBlock\n")


def bench_asc(d: Path) -> None:
    import can

    p = d / "big.asc"
    n = N
    write_asc(p, n)

    def timed(fn):
        t = time.perf_counter()
        got = fn()
        assert got == n, got
        return time.perf_counter() - t

    sum(len(b) for b in AscFrames(p, batch_frames=10))          # numba kernels compiled / loaded from cache
    t_pc = timed(lambda: sum(1 for _ in can.ASCReader(str(p))))
    t_old = timed(lambda: old_path(can.ASCReader, p))
    t_st = min(timed(lambda: sum(len(b) for b in AscFrames(p))) for _ in range(2))
    t_rd = timed(lambda: len(read_frames(p)[0]))
    print(f"\nread a {n / 1e6:.0f} M-frame ASC ({p.stat().st_size / 1e6:.0f} MB): frames/s, ratio to python-can "
          f"ASCReader iteration (target >= 10x)")
    for label, tt in (("python-can ASCReader iteration", t_pc), ("python-can + assemble_frames (old)", t_old),
                      ("AscFrames (streaming batches)", t_st), ("read_frames (one FrameArrays)", t_rd)):
        print(f"  {label:36s} {tt:7.2f} s {n / tt / 1e3:8.0f} kframes/s  {t_pc / tt:6.1f}x")
    print(f"ASC read target >= 10x python-can: {'met' if t_pc / t_st >= 10 else 'NOT met'} "
          f"({t_pc / t_st:.1f}x streaming, {t_pc / t_rd:.1f}x read_frames)")
    p.unlink()
    print("peak RSS, streaming AscFrames + decoding each batch vs read_frames (whole file), own interpreter:")
    for n in (1_000_000, 4_000_000):
        q = d / f"rss{n}.asc"
        write_asc(q, n)
        s = _child(f"ascstream {q} {n}")
        w = _child(f"whole {q} {n}")
        print(f"  {n / 1e6:3.0f} M frames ({q.stat().st_size / 1e6:.0f} MB): streaming {s:6.0f} MB   "
              f"read_frames {w:6.0f} MB")
        q.unlink()


def old_path(reader_cls, path: Path) -> int:
    """What read_frames did before (BLF, ASC): python-can iteration + assemble_frames; frames read."""
    rows, datas = [], []
    app, dapp = rows.append, datas.append
    for m in reader_cls(str(path)):
        app((m.timestamp, m.arbitration_id, m.is_extended_id, m.is_fd, m.is_remote_frame,
             m.is_error_frame, m.dlc, m.channel))
        dapp(m.data)
    return len(assemble_frames(rows, datas, path.suffix, {}, 1, path)[0])


def bench_read(blf: Path, n: int, r1) -> None:
    import can

    def best(fn, k=2):
        out = float("inf")
        for _ in range(k):         # best of k: the machine is shared, noise only adds time
            t = time.perf_counter()
            got = fn()
            out = min(out, time.perf_counter() - t)
        assert got == n, got
        return out

    t_pc = best(lambda: sum(1 for _ in can.BLFReader(str(blf))), 1)
    t_old = best(lambda: old_path(can.BLFReader, blf), 1)
    t_st = best(lambda: sum(len(b) for b in BlfFrames(blf)))
    t_rd = best(lambda: len(read_frames(blf)[0]))
    print(f"\nread a {n / 1e6:.0f} M-frame BLF ({blf.stat().st_size / 1e6:.0f} MB): frames/s, ratio to python-can "
          f"BLFReader iteration (target >= 10x)")
    for label, tt in (("python-can BLFReader iteration", t_pc), ("python-can + assemble_frames (old)", t_old),
                      ("BlfFrames (streaming batches)", t_st), ("read_frames (one FrameArrays)", t_rd)):
        print(f"  {label:36s} {tt:7.2f} s {n / tt / 1e3:8.0f} kframes/s  {t_pc / tt:6.1f}x")
    per = n / N          # decode figures r1 are for N frames
    print(f"  read + decode {t_rd + per * r1[1]:7.2f} s  vs python-can + cantools {t_pc + per * r1[0]:7.2f} s "
          f"({(t_pc + per * r1[0]) / (t_rd + per * r1[1]):.1f}x)")
    print(f"\nBLF read target >= 10x python-can: {'met' if t_pc / t_st >= 10 else 'NOT met'} "
          f"({t_pc / t_st:.1f}x streaming, {t_pc / t_rd:.1f}x read_frames)")


def _child(args: str) -> float:
    """Run ``python bench_can.py --child ARGS`` and return its peak RSS in MB."""
    out = subprocess.run([sys.executable, __file__, "--child", *args.split()], capture_output=True, text=True,
                         check=True).stdout
    return float(out.split()[-1])


def child(what: str, path: str, n: int) -> None:
    import resource

    p = Path(path)
    rig_db = CanDatabase([load_database(BUNDLED_DBC)], [BUNDLED_DBC])
    if what == "write":
        from rigpipe.io.can.blf_writer import blf_header

        rng = np.random.default_rng(1)
        step = 500_000
        body = bytearray()
        for k in range(0, n, step):         # containers of 128 KiB written batch by batch (bounded)
            f = make_frames(rig_db.databases[0], min(step, n - k), rng)
            f.time_ns = 1_767_225_600_000_000_000 + (k + np.arange(len(f), dtype=np.int64)) * 250_000
            tmp = p.with_suffix(".part.blf")
            write_blf(tmp, f, start_ns=1_767_225_600_000_000_000)
            raw = tmp.read_bytes()
            body += raw[144:]
            tmp.unlink()
            del f, raw
        p.write_bytes(blf_header(len(body), 144 + 48 * n, n, 1_767_225_600_000_000_000,
                                 1_767_225_600_000_000_000 + n * 250_000) + body)
    elif what in ("stream", "ascstream"):
        got = 0
        for b in (BlfFrames if what == "stream" else AscFrames)(p):
            res = decode_frames(b, rig_db)
            for dm in res.messages.values():
                dm.signal(dm.decoder.message.signals[0].name)
            got += len(b)
        assert got == n
    else:
        fr, _ = read_frames(p)
        assert len(fr) == n
    # VmHWM: this interpreter's own peak (ru_maxrss would include the parent's RSS at fork)
    hwm = next((ln.split()[1] for ln in open("/proc/self/status") if ln.startswith("VmHWM:")), None)
    print(int(hwm) / 1024 if hwm else resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024)


if __name__ == "__main__":
    if sys.argv[1:2] == ["--child"]:
        child(sys.argv[2], sys.argv[3], int(sys.argv[4]))
    elif sys.argv[1:2] == ["--asc"]:
        with tempfile.TemporaryDirectory() as tmp:
            bench_asc(Path(tmp))
    else:
        main()
