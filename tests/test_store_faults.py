"""Faults (issue 12 "Faults", issue 11 §5 "a partial store", §6 "stores that collide"): kill -9 at each
stage, concurrent runs, read-only and blocked output folders, full disks, empty results, and stores of
other inputs. Inputs: the demo recording generator (epoch device clock, 1.7e18 ns), 0.05 s long.

Truths are independent of the code under test: an uninterrupted ingest of the same recording (the
derived files of an interrupted-then-completed run must be byte-identical to it), the directory
listing (no temporary name may survive), the exit code and the one stderr line.
"""
from __future__ import annotations

import errno
import json
import os
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from _foundation_util import ROOT, small_demo
from rigpipe.cli.main import main
from rigpipe.errors import InputError
from rigpipe.fsutil import remove_stale, target_lock
from rigpipe.ingest_api import default_store_path, ingest
from rigpipe.io.base import RawChannel, ReadResult
from rigpipe.rig import parse_rig
from rigpipe.store import STAGES, Store, check_declared_data

DERIVED = ("derived.parquet", "metrics.json", "spectra.parquet", "recording.rrd")
ENV = {**os.environ, "PYTHONPATH": str(ROOT), "COLUMNS": "80"}


def _cli(*args, env=None, timeout=180) -> subprocess.CompletedProcess:
    """The real entry point in a subprocess, stdout piped (not a terminal), 80 columns."""
    return subprocess.run([sys.executable, "-c", "import sys; from rigpipe.cli.main import main; sys.exit(main())",
                           *map(str, args)], capture_output=True, text=True, cwd=ROOT, timeout=timeout,
                          env={**ENV, **(env or {})})


def _temps(*folders: Path) -> list[str]:
    """Every temporary name left in ``folders`` (and one level below): what a run must not leave."""
    out = []
    for f in folders:
        if not f.is_dir():
            continue
        for p in [*f.iterdir(), *(q for d in f.iterdir() if d.is_dir() for q in d.iterdir())]:
            if ".tmp" in p.name or ".old-" in p.name or p.name.endswith((".lock", ".fifo")):
                out.append(str(p.relative_to(f)))
    return sorted(out)


def _stages(store: Path) -> dict:
    return json.loads((store / "manifest.json").read_text()).get("stages", {})


@pytest.fixture(scope="module")
def rec(tmp_path_factory) -> Path:
    return small_demo(tmp_path_factory.mktemp("rec") / "run.mcap", duration=0.05)


@pytest.fixture(scope="module")
def clean(rec, tmp_path_factory) -> Path:
    """An uninterrupted ingest: the reference outputs."""
    out = tmp_path_factory.mktemp("clean") / "run.rigpipe"
    assert main(["ingest", str(rec), "--out", str(out), "--quiet"]) == 0
    return out


# --------------------------------------------------------------------------- kill -9 at each stage
@pytest.mark.parametrize("stage,left", [("store", "tmp-folder"), ("derive", ".derived.parquet.tmp-"),
                                        ("rrd", ".recording.rrd.tmp-")])
def test_kill_at_each_stage_then_the_rerun_completes(rec, clean, tmp_path, stage, left):
    # before (main 4aaa840): kill during the store left .run.rigpipe.tmp-* for ever; kill during derive
    # left a store without derived files and the rerun exited 0 in ~1 s without deriving
    src = tmp_path / "run.mcap"
    src.write_bytes(rec.read_bytes())
    out = tmp_path / "run.rigpipe"
    r = _cli("ingest", src, "--quiet", env={"RIGPIPE_TEST_KILL_AT": stage})
    assert r.returncode == -9, r.stderr                               # the hook fired (SIGKILL), not luck
    if stage == "store":
        assert not out.exists()
        left_names = [p.name for p in tmp_path.iterdir() if p.name.startswith(".run.rigpipe.tmp-")]
    else:
        left_names = [p.name for p in out.iterdir() if p.name.startswith(left)]
        st = _stages(out)
        assert st["store"]["status"] == "done" and st.get(stage, {}).get("status") != "done"
    assert left_names, "the kill should have left a temporary behind"
    chan_mtime = None if stage == "store" else (out / "channels" / "acc_loa.parquet").stat().st_mtime_ns
    r = _cli("ingest", src, "--quiet")
    assert r.returncode == 0, r.stderr
    assert _temps(tmp_path, out) == []                                # stale temporaries of the dead run removed
    for f in DERIVED:
        assert (out / f).is_file(), f
    for f in ("derived.parquet", "spectra.parquet"):                  # what an uninterrupted run writes
        assert (out / f).read_bytes() == (clean / f).read_bytes(), f
    st = _stages(out)
    assert [st[s]["status"] for s in STAGES] == ["done"] * 3
    assert st["derive"]["from"] == st["store"]["hash"] and st["rrd"]["from"] == st["derive"]["hash"]
    if chan_mtime is not None:                                        # only the missing stages ran
        assert (out / "channels" / "acc_loa.parquet").stat().st_mtime_ns == chan_mtime


def test_remove_stale_by_owner_and_age_never_a_live_one(tmp_path):
    dead = subprocess.run([sys.executable, "-c", "import os; print(os.getpid())"], capture_output=True,
                          text=True).stdout.strip()
    live = subprocess.Popen([sys.executable, "-c", "import time; time.sleep(60)"])
    try:
        time.sleep(0.2)
        names = {
            f".x.rigpipe.tmp-{dead}-ab12cd": "dir",              # owner ended: stale
            f".x.rigpipe.tmp-{live.pid}-ef34gh": "dir",          # owner alive: kept
            f".y.parquet.tmp-{live.pid}-zz99zz.parquet": "old",  # id alive but started after the change: reused
            ".x.rigpipe.tmp-legacy1": "old",                     # no owner, 2 h old: stale
            ".x.rigpipe.tmp-legacy2": "dir",                     # no owner, just written: kept
            f".z.rigpipe.old-{dead}": "dir",                     # moved aside by a dead owner, z missing: restored
        }
        for n, how in names.items():
            p = tmp_path / n
            p.mkdir() if how == "dir" else p.write_text("x")
            if n.startswith(".z."):
                (p / "manifest.json").write_text("{}")
            if how == "old":
                os.utime(p, (time.time() - 7200, time.time() - 7200))
        removed = remove_stale(tmp_path)
        assert sorted(removed) == sorted([f".x.rigpipe.tmp-{dead}-ab12cd", f".y.parquet.tmp-{live.pid}-zz99zz.parquet",
                                          ".x.rigpipe.tmp-legacy1", f".z.rigpipe.old-{dead}"])
        assert sorted(p.name for p in tmp_path.iterdir()) == sorted(
            [f".x.rigpipe.tmp-{live.pid}-ef34gh", ".x.rigpipe.tmp-legacy2", "z.rigpipe"])
        assert (tmp_path / "z.rigpipe" / "manifest.json").is_file()
        # restricted to one target's names
        (tmp_path / f".other.tmp-{dead}-q").mkdir()
        assert remove_stale(tmp_path, "x.rigpipe") == [] and (tmp_path / f".other.tmp-{dead}-q").exists()
    finally:
        live.kill()
        live.wait()


# --------------------------------------------------------------------------- concurrent runs
def test_a_second_run_waits_for_the_lock_then_fails_clearly(rec, tmp_path):
    # before: a second `ingest --force` replaced the store under the first, which failed with
    # FileNotFoundError (.recording.rrd.*.tmp.rrd) after its folder was moved away
    out = tmp_path / "run.rigpipe"
    holder = subprocess.Popen([sys.executable, "-c", (       # holds the store's lock until told to stop
        "import sys; from rigpipe.fsutil import target_lock\n"
        f"with target_lock({str(out)!r}):\n    print('locked', flush=True); sys.stdin.readline()")],
        stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True, env=ENV)
    try:
        assert holder.stdout.readline().strip() == "locked"
        r = _cli("ingest", rec, "--out", out, "--force", "--no-derive", env={"RIGPIPE_LOCK_TIMEOUT_S": "0.5"})
        assert r.returncode == 2
        waiting = f"waiting: {out} is being written by another rigpipe process (pid {holder.pid}); waiting up to"
        assert r.stderr.splitlines() == [f"{waiting} 0.5 s",
                                         f"error: {out}: another rigpipe process (pid {holder.pid}) is writing it; "
                                         f"waited 0.5 s (RIGPIPE_LOCK_TIMEOUT_S); try again when it has finished"]
        assert not out.exists()
        # with the default bound it waits, and does its work once the holder is done
        second = subprocess.Popen([sys.executable, "-c", "import sys; from rigpipe.cli.main import main; "
                                   "sys.exit(main())", "ingest", str(rec), "--out", str(out), "--force",
                                   "--no-derive"], stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                                  text=True, env={**ENV, "RIGPIPE_LOCK_TIMEOUT_S": "90"})
        assert second.stderr.readline().startswith(waiting)
        holder.stdin.write("release\n")
        holder.stdin.flush()
        stdout, _ = second.communicate(timeout=120)
        assert second.returncode == 0 and "acc_loa" in stdout      # its table (80 columns, piped)
    finally:
        holder.kill()
        holder.wait(30)
    assert Store.open(out).stage_done("store") and _temps(tmp_path) == []


def test_two_concurrent_force_ingests_both_succeed(rec, tmp_path):
    out = tmp_path / "run.rigpipe"
    cmd = [sys.executable, "-c", "import sys; from rigpipe.cli.main import main; sys.exit(main())",
           "ingest", str(rec), "--out", str(out), "--force", "--quiet"]
    procs = [subprocess.Popen(cmd, stderr=subprocess.PIPE, text=True, env=ENV) for _ in range(2)]
    errs = [p.communicate(timeout=240)[1] for p in procs]
    assert [p.returncode for p in procs] == [0, 0], errs
    assert [s["status"] for s in _stages(out).values()] == ["done"] * 3
    assert all((out / f).is_file() for f in DERIVED) and _temps(tmp_path, out) == []


def test_a_store_rebuilt_under_a_derive_is_detected(rec, tmp_path):
    from rigpipe.derive import derive_store

    src = tmp_path / "run.mcap"
    src.write_bytes(rec.read_bytes())
    out = tmp_path / "run.rigpipe"
    ingest(src, out=out, derive=False)
    st = Store.open(out)                                      # a derive opened this store ...
    src.write_bytes(small_demo(tmp_path / "other.mcap", duration=0.06).read_bytes())
    ingest(src, out=out, force=True, derive=False)           # ... another run rebuilt it meanwhile
    with pytest.raises(InputError, match="rebuilt or removed by another rigpipe run"):
        with st.writing_stage("derive", {}):
            pass
    derive_store(out)                                         # a fresh derive is fine
    assert Store.open(out).stage_done("derive")


# --------------------------------------------------------------------------- output location
def _no_decode(monkeypatch):
    from rigpipe.io import mcap_reader

    def boom(*a, **k):
        raise AssertionError("decoded before checking the output folder")
    monkeypatch.setattr(mcap_reader.McapReader, "read", boom)


@pytest.fixture
def read_only(tmp_path):
    """A folder (filled first by the test) made read-only: a read-only tmpfs when root (root writes
    through mode bits), else mode 0555. Yields (folder, make_read_only, expected message part)."""
    ro = tmp_path / "ro"
    ro.mkdir()
    state = {}

    def make(fill=None):
        if os.geteuid() == 0:
            if subprocess.run(["mount", "-t", "tmpfs", "-o", "size=16m", "tmpfs", str(ro)],
                              capture_output=True).returncode:
                pytest.skip("running as root (mode bits do not stop writes) and cannot mount a tmpfs")
            state["mounted"] = True
            if fill:
                fill(ro)
            subprocess.run(["mount", "-o", "remount,ro", str(ro)], check=True)
            return "read-only file system"
        if fill:
            fill(ro)
        for p in [ro, *ro.rglob("*")]:
            if p.is_dir():
                p.chmod(0o555)
        state["chmod"] = True
        return "permission denied"
    yield ro, make
    if state.get("mounted"):
        subprocess.run(["umount", str(ro)], check=True)
    elif state.get("chmod"):
        for p in [ro, *ro.rglob("*")]:
            if p.is_dir():
                p.chmod(0o755)


def test_read_only_target_is_refused_before_decoding(rec, read_only, monkeypatch, capsys):
    # before: OSError [Errno 30] after the whole decode, exit 1
    ro, make = read_only
    why = make()
    _no_decode(monkeypatch)
    assert main(["ingest", str(rec), "--out", str(ro / "run.rigpipe"), "--quiet"]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith(f"error: {ro / 'run.rigpipe'}: cannot write: ") and len(err.splitlines()) == 1
    assert why in err


def test_derive_into_a_read_only_store_is_refused_before_the_chain(clean, read_only, monkeypatch, capsys):
    import shutil

    from rigpipe import derive as derive_mod

    ro, make = read_only
    why = make(lambda d: shutil.copytree(clean, d / "run.rigpipe"))
    monkeypatch.setattr(derive_mod, "derive_store", lambda *a, **k: pytest.fail("derived before the check"))
    assert main(["derive", str(ro / "run.rigpipe"), "--quiet"]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith(f"error: {ro / 'run.rigpipe' / 'derived.parquet'}: cannot write: ") and why in err


@pytest.mark.parametrize("out", ["afile/run.rigpipe", "afile/sub/run.rigpipe"])
def test_a_file_in_the_way_is_refused_before_decoding(rec, tmp_path, monkeypatch, capsys, out):
    # before: FileExistsError / NotADirectoryError, exit 1
    (tmp_path / "afile").write_text("not a folder")
    _no_decode(monkeypatch)
    assert main(["ingest", str(rec), "--out", str(tmp_path / out), "--quiet"]) == 2
    assert capsys.readouterr().err.strip() == (f"error: {tmp_path / out}: cannot write: {tmp_path / 'afile'} "
                                              f"is a file, not a folder")


def test_missing_parents_are_created_and_removed_again_on_failure(tmp_path, capsys):
    bad = tmp_path / "bad.mcap"                                 # truncated: fails while decoding
    data = small_demo(tmp_path / "whole.mcap", duration=0.05).read_bytes()
    (tmp_path / "whole.mcap").unlink()
    bad.write_bytes(data[: len(data) // 2])
    assert main(["ingest", str(bad), "--out", str(tmp_path / "a" / "b" / "run.rigpipe"), "--quiet"]) == 2
    assert "Traceback" not in capsys.readouterr().err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["bad.mcap"]


# --------------------------------------------------------------------------- full disk
def _enospc(*a, **k):
    raise OSError(errno.ENOSPC, "No space left on device")


def test_injected_enospc_in_each_stage(rec, tmp_path, monkeypatch, capsys):
    # before: exit 1 "OSError: [Errno 28]" and a store without derived outputs that a rerun never derived
    import pyarrow.parquet as pq

    from rigpipe import store_writer
    from rigpipe.viz import rerun_log

    out = tmp_path / "run.rigpipe"
    # store stage: nothing at all survives
    monkeypatch.setattr(store_writer.ParquetSink, "write", _enospc)
    assert main(["ingest", str(rec), "--out", str(out), "--quiet"]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith(f"error: {out}: no space left on device (about ") and "MB free on its file system" in err
    assert sorted(p.name for p in tmp_path.iterdir()) == []
    monkeypatch.undo()
    # derive stage: the store stays (complete), the derive is recorded as failed, no derived file, retried
    real = pq.write_table
    monkeypatch.setattr(pq, "write_table", lambda t, where, *a, **k: _enospc() if ".spectra." in str(where)
                        else real(t, where, *a, **k))
    assert main(["ingest", str(rec), "--out", str(out), "--quiet"]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith(f"error: {out / 'derived.parquet'}: no space left on device (about ")
    d = _stages(out)["derive"]
    assert d["status"] == "failed" and d["retry"] is True and "no space left" in d["error"]
    assert sorted(p.name for p in out.iterdir()) == ["channels", "manifest.json"]
    monkeypatch.undo()
    # rrd stage: the copy's write fails -> InputError, bounded, nothing half-written
    monkeypatch.setattr(rerun_log, "open", lambda p, mode="r", **k: _Full() if "w" in mode else open(p, mode, **k),
                        raising=False)
    t0 = time.monotonic()
    assert main(["ingest", str(rec), "--out", str(out), "--quiet"]) == 2
    assert time.monotonic() - t0 < 120
    assert capsys.readouterr().err.strip().startswith(f"error: {out / 'recording.rrd'}: no space left on device")
    assert _stages(out)["derive"]["status"] == "done" and _stages(out)["rrd"]["status"] == "failed"
    assert not (out / "recording.rrd").exists() and _temps(tmp_path, out) == []
    monkeypatch.undo()
    assert main(["ingest", str(rec), "--out", str(out), "--quiet"]) == 0
    assert all((out / f).is_file() for f in DERIVED)


class _Full:
    """A file whose every write fails like a full disk."""

    def __enter__(self):
        return self

    def __exit__(self, *a):
        return False

    write = staticmethod(_enospc)


def test_full_tmpfs_then_more_space(rec, clean, tmp_path):
    # the real thing, when allowed (root): 16 MB-class failures hung Rerun for > 10 min before
    if os.geteuid() != 0:
        pytest.skip("mounting a small tmpfs needs root; the injected ENOSPC test covers the logic")
    mnt = tmp_path / "mnt"
    mnt.mkdir()
    sizes = {f: (clean / f).stat().st_size for f in DERIVED}
    store_kb = sum(p.stat().st_size for p in (clean / "channels").iterdir()) // 1024
    if subprocess.run(["mount", "-t", "tmpfs", "-o", f"size={store_kb // 2}k", "tmpfs", str(mnt)],
                      capture_output=True).returncode:
        pytest.skip("cannot mount a tmpfs here")
    try:
        out = mnt / "run.rigpipe"
        for size_kb, failing in ((store_kb // 2, None), (store_kb + 64 + sizes["derived.parquet"] // 1024, "derived"),
                                 (store_kb + 64 + (sizes["derived.parquet"] + sizes["spectra.parquet"]
                                                   + sizes["metrics.json"] + sizes["recording.rrd"] // 2) // 1024,
                                  "recording.rrd")):
            subprocess.run(["mount", "-o", f"remount,size={size_kb}k", str(mnt)], check=True)
            r = _cli("ingest", rec, "--out", out, "--quiet", timeout=120)       # never hangs
            assert r.returncode == 2, r.stderr
            line = r.stderr.strip()
            assert len(line.splitlines()) == 1 and "no space left on device" in line and "MB free" in line, line
            if failing is None:
                assert not out.exists()
            else:
                assert failing in line and _stages(out)["store"]["status"] == "done"
            assert _temps(mnt, out) == [], line
        subprocess.run(["mount", "-o", f"remount,size={4 * sum(sizes.values()) // 1024 + store_kb}k", str(mnt)],
                       check=True)
        r = _cli("ingest", rec, "--out", out, "--quiet")
        assert r.returncode == 0 and all((out / f).is_file() for f in DERIVED), r.stderr
        assert (out / "derived.parquet").read_bytes() == (clean / "derived.parquet").read_bytes()
    finally:
        subprocess.run(["umount", str(mnt)])


# --------------------------------------------------------------------------- a failed derive (issue 11 §5)
def test_a_failed_derive_leaves_no_temporaries_and_says_why(rec, tmp_path, monkeypatch, capsys):
    import pyarrow.parquet as pq

    out = tmp_path / "run.rigpipe"
    real = pq.write_table

    def crash(t, where, *a, **k):
        if ".spectra." in str(where):
            raise RuntimeError("writer crashed")
        return real(t, where, *a, **k)
    monkeypatch.setattr(pq, "write_table", crash)
    assert main(["ingest", str(rec), "--out", str(out), "--quiet"]) == 1      # an internal error stays exit 1 ...
    assert "internal error: RuntimeError: writer crashed" in capsys.readouterr().err
    assert sorted(p.name for p in out.iterdir()) == ["channels", "manifest.json"]  # ... but nothing partial
    d = _stages(out)["derive"]
    assert d == {"status": "failed", "from": _stages(out)["store"]["hash"], "retry": True,
                 "error": "internal error: RuntimeError: writer crashed"}
    assert "processing_chain" not in json.loads((out / "manifest.json").read_text())
    monkeypatch.undo()
    assert main(["ingest", str(rec), "--out", str(out), "--quiet"]) == 0      # the rerun completes it
    assert all((out / f).is_file() for f in DERIVED) and _temps(tmp_path, out) == []


def test_an_underivable_store_is_recorded_and_not_retried(tmp_path, capsys):
    rec = small_demo(tmp_path / "short.mcap", duration=0.004)
    assert main(["ingest", str(rec), "--quiet"]) == 0
    out = tmp_path / "short.rigpipe"
    d = _stages(out)["derive"]
    assert d["status"] == "failed" and d["retry"] is False and d["error"]
    assert json.loads((out / "manifest.json").read_text())["derived"]["error"] == d["error"]
    mtime = (out / "manifest.json").stat().st_mtime_ns
    assert main(["ingest", str(rec)]) == 0                       # not tried again; the reason is repeated
    assert f"warning: derive skipped: {d['error']}" in capsys.readouterr().err
    assert (out / "manifest.json").stat().st_mtime_ns == mtime


# --------------------------------------------------------------------------- results that look like success
def test_salvage_of_nothing_is_an_error(rec, tmp_path, capsys):
    # before: `ingest --salvage` of an MCAP whose every chunk fails its CRC exited 0 with 0 channels
    import struct

    from _foundation_util import chunks

    b = bytearray(rec.read_bytes())
    for _, a, _ in chunks(rec):
        b[a + 24:a + 28] = struct.pack("<I", struct.unpack_from("<I", b, a + 24)[0] ^ 0x5A5A5A5A)
    bad = tmp_path / "allbad.mcap"
    bad.write_bytes(bytes(b))
    assert main(["ingest", str(bad), "--salvage", "--quiet"]) == 2
    # the MCAP reader's own count comes first (issue 12): one line with what was tried and lost
    err = capsys.readouterr().err.strip()
    assert "\n" not in err and err.startswith(f"error: {bad}: --salvage recovered nothing (0 of 1 chunks read")
    assert "0 of 5 sensors with data" in err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["allbad.mcap"]


def test_a_declared_sensor_without_data():
    rig = parse_rig(__import__("_foundation_util").demo_module().RIG_TOML)
    t = 1_700_000_000_000_000_000 + np.arange(100, dtype=np.int64) * 19_531
    chans = [RawChannel(s.name, "accelerometer", t if s.name != "acc_radial" else t[:0],
                        {"value": np.zeros(100 if s.name != "acc_radial" else 0)})
             for s in rig.sensors if s.name != "enc_gear"]
    with pytest.raises(InputError, match=r"^run.mcap: no data for 2 of the 5 sensors the rig declares: "
                                         r"enc_gear \(no channel\), acc_radial \(0 samples\); check"):
        check_declared_data(ReadResult(list(chans)), rig, "run.mcap")
    res = ReadResult(list(chans))
    check_declared_data(res, rig, "run.mcap", salvage=True)
    assert res.warnings == ["no data recovered for 2 of the 5 sensors the rig declares: enc_gear (no channel), "
                            "acc_radial (0 samples); 300 samples kept for the other 3"]


# --------------------------------------------------------------------------- stores of other inputs (issue 11 §6)
def test_default_store_paths_do_not_collide():
    # before: x.asc, x.trc, x.blf, x.mcap all -> x.rigpipe
    names = ["x.mcap", "x.asc", "x.trc", "x.blf", "x.asc.gz", "x.blf.gz", "x.log", "x.csv", "x.mf4", "x.MCAP"]
    paths = [default_store_path(Path("d") / n) for n in names]
    assert len(set(paths[:-1])) == len(names) - 1
    assert paths[0] == Path("d/x.rigpipe") and paths[3] == Path("d/x.blf.rigpipe") and paths[-1] == paths[0]
    assert [default_store_path(Path("d") / n) for n in names] == paths            # deterministic


def test_the_store_of_another_input_is_never_offered_to_force(rec, tmp_path, capsys):
    a = tmp_path / "x.mcap"
    a.write_bytes(rec.read_bytes())
    b = small_demo(tmp_path / "y.mcap", duration=0.06)
    out = tmp_path / "x.rigpipe"
    assert main(["ingest", str(a), "--no-derive", "--quiet"]) == 0
    before = (out / "manifest.json").read_bytes()
    assert main(["ingest", str(b), "--out", str(out), "--no-derive", "--quiet"]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith(f"error: {out}: holds the store of another input ({a}, SHA-256 ")
    assert err.endswith("choose another --out for this one") and "--force" not in err
    assert (out / "manifest.json").read_bytes() == before
    # the same file, changed: that is this input's store, --force is the remedy
    a.write_bytes(b.read_bytes())
    assert main(["ingest", str(a), "--no-derive", "--quiet"]) == 2
    assert "holds a store of this input made from other bytes (the file changed since); use --force" in \
        capsys.readouterr().err


def test_mcap_and_can_log_of_one_stem_get_their_own_stores(tmp_path):
    # synth --can writes x.mcap and x.blf side by side; each ingest (and its rerun) finds its own store
    m = tmp_path / "x.mcap"
    m.write_bytes((ROOT / "recordings" / "demo.mcap").read_bytes())
    blf = tmp_path / "x.blf"
    blf.write_bytes((ROOT / "recordings" / "can_rig.blf").read_bytes())
    rig = tmp_path / "x.rig.toml"
    rig.write_text((ROOT / "recordings" / "can_rig.rig.toml").read_text())
    (tmp_path / "rig_encoders.dbc").write_bytes((ROOT / "schemas" / "can" / "rig_encoders.dbc").read_bytes())
    sm = ingest(m, derive=False)
    sb = ingest(blf, derive=False)
    assert (sm.path, sb.path) == (tmp_path / "x.rigpipe", tmp_path / "x.blf.rigpipe")
    assert Path(sm.manifest["input"]["path"]) == m.resolve() and Path(sb.manifest["input"]["path"]) == blf.resolve()
    assert ingest(m, derive=False).path == sm.path and ingest(blf, derive=False).path == sb.path


def test_lock_is_reentrant_and_leaves_no_file(tmp_path):
    t = tmp_path / "s.rigpipe"
    with target_lock(t):
        assert (tmp_path / ".s.rigpipe.lock").read_text().strip() == str(os.getpid())
        with target_lock(t):
            pass
        assert (tmp_path / ".s.rigpipe.lock").exists()
    assert list(tmp_path.iterdir()) == []


def test_a_rerun_removes_a_dead_runs_temporary_inside_a_complete_store(clean, tmp_path):
    import shutil

    out = tmp_path / "run.rigpipe"
    shutil.copytree(clean, out)
    dead = subprocess.run([sys.executable, "-c", "import os; print(os.getpid())"], capture_output=True,
                          text=True).stdout.strip()
    junk = out / f".manifest.json.tmp-{dead}-k1ll3d.json"     # a manifest rewrite killed after its stage
    junk.write_text("{")
    live = out / f".manifest.json.tmp-{os.getpid()}-l1ve00.json"   # this (live) process's own: kept
    live.write_text("{")
    src = Path(json.loads((out / "manifest.json").read_text())["input"]["path"])
    ingest(src, out=out)
    assert not junk.exists() and live.exists()
