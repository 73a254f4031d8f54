"""``rigpipe.ingest``: recording -> channel store, usable from a notebook.

>>> import rigpipe
>>> st = rigpipe.ingest("recordings/demo.mcap")          # doctest: +SKIP
>>> st.channel_names, st.frame("acc_pinion").head()      # doctest: +SKIP

Steps: find the reader by suffix (:mod:`rigpipe.io.base`), load the rig
description (``--rig`` file, else the ``rig.toml`` the recording carries),
decode, clean and write the store in one streaming pass (:func:`rigpipe.store.write_store_stream`), then the
post-ingest stage (:func:`_post_ingest`: derive, then the Rerun `recording.rrd`).

Before decoding, the output folder is checked (writable, no file in the way) and the
store's lock is taken for the whole run; a rerun completes the stages its store has not
(see ``rigpipe.store``, "Stages").
"""
from __future__ import annotations

import dataclasses
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path
from typing import Callable

from rigpipe.errors import InputError
from rigpipe.fsutil import prepare_output, remove_created, remove_stale, target_lock
from rigpipe.io.base import open_reader
from rigpipe.rig import TIME_SOURCES, Rig, load_rig, parse_rig
from rigpipe.store import (Store, _existing_manifest, check_declared_data, sha256_file, stale_store_message,
                           write_store_stream)


def default_store_path(recording: str | Path) -> Path:
    """The store folder beside the recording: ``run.mcap`` -> ``run.rigpipe``; any other file
    keeps its whole name, ``run.blf`` -> ``run.blf.rigpipe``, ``run.asc.gz`` -> ``run.asc.gz.rigpipe``.

    A function of the name only (a rerun finds its store), and ``x.mcap``, ``x.asc``, ``x.blf``,
    ``x.trc`` in one folder (``synth --can`` writes such pairs) get stores that do not collide.
    """
    p = Path(recording)
    if p.suffix.lower() == ".mcap":
        return p.with_name(p.stem + ".rigpipe")
    return p.with_name(p.name + ".rigpipe")


def resolve_rig(reader, rig: str | Path | Rig | None) -> Rig:
    """The rig description: ``rig`` if given (path, TOML text or Rig), else the recording's ``rig.toml``."""
    if isinstance(rig, Rig):
        return rig
    if rig is not None:
        return load_rig(Path(rig) if not isinstance(rig, str) or "\n" not in rig else rig)
    text = reader.read_rig_toml()
    if text is None:
        raise InputError(f"{reader.path}: no rig description ({reader.rig_toml_lookup()}); "
                         "pass --rig FILE to give one")
    return parse_rig(text, f"{reader.path}:rig.toml", reader.path.resolve().parent)


def ingest(path: str | Path, rig: str | Path | Rig | None = None, out: str | Path | None = None,
           force: bool = False, salvage: bool = False, quiet: bool = True,
           progress: Callable[[str, int, int], None] | None = None, time_source: str | None = None,
           derive: bool = True, rrd: str | None = None, rrd_windows: list[str] | None = None,
           workers: int | None = 1, scheduler: str | None = None) -> Store:
    """Ingest a recording into a channel store and return it.

    Parameters
    ----------
    path : the recording (``.mcap``; CAN logs when their readers are installed)
    rig : rig description override (path or TOML text or :class:`rigpipe.rig.Rig`);
        default: the ``rig.toml`` attachment of the recording
    out : store folder; default ``<stem>.rigpipe`` beside the recording
    force : rebuild an existing store
    salvage : keep what was recovered from a truncated or damaged file (with warnings)
    quiet : no warnings on stderr
    progress : callable(stage, done, total); stages ``read`` (bytes), ``write`` (channels cleaned
        and written), then ``derive:<step>`` for each step of derive_store and ``rerun`` (writing
        recording.rrd), both with done = total = 0
    time_source : ``header`` | ``log`` | ``publish`` for ROS 2 messages (default: the rig's
        ``[recording] time_source``, else ``header``)
    derive : run the post-ingest stage (derive) when it is available
    rrd, rrd_windows : what ``recording.rrd`` holds at full rate: ``rrd`` "default" | "full" (None:
        default), ``rrd_windows`` ``"START:END"`` strings, s from the recording start
        (:func:`rigpipe.viz.rrd_plan.plan`); given for a store whose .rrd was written with other
        ones, the .rrd is rewritten
    workers, scheduler : where derive runs its blocks (:func:`rigpipe.derive.derive_store`)

    Returns
    -------
    :class:`rigpipe.store.Store`

    Raises
    ------
    InputError
        One line naming the file and the problem; nothing is left behind.
    """
    from rigpipe.viz.rrd_plan import check_options

    check_options(rrd, rrd_windows)             # a malformed --rrd-window fails before any work
    path = Path(path)
    reader = open_reader(path)
    rig_obj = resolve_rig(reader, rig)
    if time_source is not None:
        if time_source not in TIME_SOURCES:
            raise InputError(f"--time: must be one of {', '.join(TIME_SOURCES)} (got {time_source!r})")
        rig_obj = dataclasses.replace(rig_obj, time_source=time_source)
    out_path = Path(out) if out is not None else default_store_path(path)
    if out_path.resolve() == path.resolve():
        raise InputError(f"{out_path}: the output folder would replace the input")
    created = prepare_output(out_path)          # writable, no file in the way: before decoding
    try:
        with target_lock(out_path, quiet=quiet):
            remove_stale(out_path.parent, out_path.name)
            store = _existing_store(out_path, path, rig_obj, force)
            if store is not None:
                remove_stale(store.path)        # e.g. a manifest rewrite killed after its stage was recorded
            else:
                store = _decode_and_store(reader, path, rig_obj, out_path, force, salvage, quiet, progress)
            if derive:
                _post_ingest(store, quiet=quiet, progress=progress, rrd=rrd, rrd_windows=rrd_windows,
                             workers=workers, scheduler=scheduler)
    except BaseException:
        remove_created(created)
        raise
    return store


def _existing_store(out_path: Path, path: Path, rig: Rig, force: bool) -> Store | None:
    """The store at ``out_path`` when it is up to date (idempotent: no decoding again), else None
    (to be written); InputError when it must not be replaced (another input's store, not a store)."""
    if not out_path.exists():
        return None
    existing = _existing_manifest(out_path)
    if existing is None:
        if force and out_path.is_dir() and not any(out_path.iterdir()):
            return None
        raise InputError(f"{out_path}: exists and is not a rigpipe store; choose another --out")
    if force:
        return None
    st = Store.open(out_path)
    sha = sha256_file(path)
    if _up_to_date(st, sha, rig):
        return st
    raise InputError(stale_store_message(out_path, existing, path, sha, rig.text))


def _decode_and_store(reader, path: Path, rig_obj: Rig, out_path: Path, force: bool, salvage: bool, quiet: bool,
                      progress) -> Store:
    """Decode and store in one streaming pass (:meth:`Reader.iter_blocks` into
    :func:`rigpipe.store.write_store_stream`): memory bounded by the reorder window and a few
    chunks, not the recording. The input is hashed on a second thread meanwhile (hashlib
    releases the GIL); the declared-data check and the reader's warnings come once every
    fragment is read, before the manifest is written."""
    with ThreadPoolExecutor(max_workers=1) as pool:
        sha_future = pool.submit(sha256_file, path)
        read_progress = None if progress is None else (lambda d, t: progress("read", d, t))
        fragments = reader.iter_blocks(rig_obj, salvage=salvage, progress=read_progress)

        def finish_read(samples: dict[str, int]):
            raw = reader.read_info
            check_declared_data(raw, rig_obj, path, salvage, samples=samples)
            if not quiet:
                import sys

                for w in raw.warnings:
                    print(f"warning: {w}", file=sys.stderr)
            return raw

        write_progress = None if progress is None else (lambda d, t: progress("write", d, t))
        try:
            return write_store_stream(fragments, finish_read, rig_obj, out_path, path, force=force,
                                      input_sha256=sha_future.result, reader_name=type(reader).__name__,
                                      progress=write_progress)
        finally:
            fragments.close()


def _up_to_date(st: Store, sha: str, rig: Rig) -> bool:
    import rigpipe

    m = st.manifest
    return (m.get("input", {}).get("sha256") == sha and m.get("rig", {}).get("text") == rig.text
            and m.get("rigpipe_version") == rigpipe.__version__)


def _post_ingest(store: Store, quiet: bool = True, progress: Callable[[str, int, int], None] | None = None,
                 rrd: str | None = None, rrd_windows: list[str] | None = None,
                 workers: int | None = 1, scheduler: str | None = None):
    """The stages ``rigpipe ingest`` runs after writing the store: derive + ``recording.rrd``,
    each only when the store has not completed it (a rerun after a kill or a full disk
    completes what is missing; a derive made by ``rigpipe derive`` with other settings is kept).
    ``progress`` sees the stages ``derive:<step>`` and ``rerun``. ``rrd``, ``rrd_windows``: see
    :func:`ingest` (checked against the record's length before deriving).

    A run-up is derived with speed-binned metrics (``unsteady="bin"``), and the number
    of harmonics is lowered to fit slow sources (``fit_to_sources``). When the
    recording cannot be derived (e.g. too short), the store is kept, the reason is
    recorded in the manifest (``derived.error`` and ``stages.derive``) and printed unless
    ``quiet``; a rerun does not try again. An environment error (full disk) is raised
    (exit 2) and recorded as a failure a rerun retries.
    This orchestration lives here, above the layers, so that ``rigpipe.derive``
    imports nothing from ``rigpipe.viz``.

    Returns
    -------
    rigpipe.derive.DeriveResult, or None (not derivable, or derived before)
    """
    import sys

    from rigpipe.viz import rrd_plan

    res = None
    with target_lock(store.path, quiet=quiet):
        store.manifest = Store.open(store.path).manifest
        rrd_plan.plan(store, rrd, rrd_windows)     # an --rrd-window past the record's end: before deriving
        if not store.stage_done("derive"):
            from rigpipe.derive import derive_store

            try:
                res = derive_store(store.path, unsteady="bin", fit_to_sources=True, workers=workers, scheduler=scheduler,
                                   progress=None if progress is None else (lambda s: progress(f"derive:{s}", 0, 0)))
            except InputError as exc:
                if getattr(exc, "retry", False):
                    raise
                store.fail_stage("derive", exc, entries={"derived": {"error": str(exc)}})
                if not quiet:
                    print(f"warning: derive skipped: {exc}", file=sys.stderr)
                return None
            except Exception as exc:
                store.fail_stage("derive", exc)
                raise
            store.manifest = Store.open(store.path).manifest
        elif store.stage("derive").get("status") == "failed":
            if not quiet:
                print(f"warning: derive skipped: {store.stage('derive').get('error')}", file=sys.stderr)
            return None
        if not store.stage_done("rrd") or rrd_plan.needs_rewrite(store, rrd, rrd_windows):
            from rigpipe.viz.rerun_log import write_recording

            if progress is not None:
                progress("rerun", 0, 0)
            # recording.rrd reads every signal from the store's files (a long record's result holds none)
            write_recording(store.path, res, rrd=rrd, windows=rrd_windows)
        store.manifest = Store.open(store.path).manifest
    if not quiet and res is not None and (res.metrics.get("gaps") or {}).get("count"):
        from rigpipe.derive import gap_line

        print(f"warning: {gap_line(res.metrics['gaps'])}", file=sys.stderr)
    return res
