"""``compare`` orchestration: a recording or store in, ``comparison.json``, ``report.html`` and
``compare.rrd`` out — the end-to-end job ``rigpipe compare`` runs.

Beside :mod:`rigpipe.ingest_api`, one layer above the domain packages: it ingests a recording
given instead of a store (:func:`rigpipe.ingest_api.ingest`), calls the domain
(:mod:`rigpipe.compare.run`: the model at the measured operating point through the identical
chain, tables, verdict; pure functions returning a
:class:`~rigpipe.compare.table.Comparison`), and writes the outputs with
:mod:`rigpipe.viz.compare_rerun` and :mod:`rigpipe.report.html`, under the store's lock when
they go into the store. ``rigpipe.compare`` imports nothing from here
(tests/test_architecture_doc.py).
"""
from __future__ import annotations

import contextlib
import json
import time
from pathlib import Path
from typing import Callable

from rigpipe.compare.run import add_baseline, compare_one, compare_store
from rigpipe.compare.table import Comparison
from rigpipe.errors import InputError
from rigpipe.fsutil import atomic_write_text, target_lock


def open_store(rec_or_store: str | Path, rig=None, progress: Callable[[str], None] | None = None,
               start_s: float | None = None, stop_s: float | None = None):
    """A derived :class:`rigpipe.store.Store` for a recording file (ingested, idempotently) or a store folder.
    ``start_s``/``stop_s`` (s since the recording start): derived over that range only (derived again
    when the store's derive covers another range: the store's derived files then hold that range, the
    manifest's ``derived.time_range`` says which, and ``rigpipe derive STORE`` restores the whole record)."""
    from rigpipe.store import Store

    p = Path(rec_or_store)
    if not p.exists():
        raise InputError(f"{p}: no such recording or store")
    if p.is_dir():
        st = Store.open(p)
    else:
        from rigpipe.ingest_api import ingest

        if progress:
            progress(f"ingest {p.name}")
        st = ingest(p, rig=rig, quiet=True)
    want = None if start_s is None and stop_s is None else {"from_s": start_s, "to_s": stop_s}
    have = (st.manifest.get("derived") or {}).get("time_range")
    have = None if not have else {"from_s": have.get("from_s"), "to_s": have.get("to_s")}
    if "processing_chain" not in st.manifest or want != have:
        from rigpipe.derive import derive_store

        if progress:
            progress(f"derive {st.path.name}")
        derive_store(st.path, unsteady="bin", start_s=start_s, stop_s=stop_s)
        st = Store.open(st.path)
    return st


def compare(rec_or_store, model, baseline=None, out=None, use_card_pair: bool = False, *, spawn: bool = False,
            rig=None, write: bool = True, progress: Callable[[float, str], None] | None = None,
            max_speed_spread: float | None = None, start_s: float | None = None,
            stop_s: float | None = None) -> Comparison:
    """Compare a recording (or store) with a model card; optionally the effect of a change.

    Parameters
    ----------
    rec_or_store : path of a recording (ingested and derived when needed) or of a ``.rigpipe`` store
    model : card name (bundled, ``sims/<name>.toml``), card path, or a loaded
        :class:`rigpipe.dynamics.cards.Card`
    baseline : recording or store before the change (e.g. the unmodified pair), optional
    out : output folder (default ``<store>/compare_<card>/``)
    use_card_pair : simulate the card's own pair when it differs from the recording's
    spawn : open the Rerun viewer on the written ``compare.rrd``
    rig : rig description for a recording that carries none
    write : write ``comparison.json``, ``report.html`` and ``compare.rrd``
    progress : callable(fraction, what)
    max_speed_spread : limit on (max − min)/mean of the segment speeds (default twice
        the chain's ``max_speed_variation``, which is a ± fraction)
    start_s, stop_s : compare only the measured part in this range, s since the recording start
        (the recording is derived over it, see :func:`open_store`; the baseline is used whole)

    Returns
    -------
    Comparison (``outputs`` holds the written paths)

    Raises
    ------
    InputError
        Unknown card (the bundled ones are listed), a differing gear pair without
        ``use_card_pair``, an unsteady recording, unreadable inputs.
    """
    from rigpipe.dynamics.cards import load_card

    t_all = time.perf_counter()
    say = progress or (lambda f, w: None)
    card = load_card(model) if isinstance(model, (str, Path)) else model
    say(0.02, "store")
    st = open_store(rec_or_store, rig=rig, progress=lambda w: say(0.05, w), start_s=start_s, stop_s=stop_s)

    def sub(lo, hi):
        return lambda f, w: say(lo + (hi - lo) * f, w)

    c = compare_store(st, card, use_card_pair=use_card_pair, max_speed_spread=max_speed_spread,
                      progress=sub(0.05, 0.55 if baseline is not None else 0.85), with_baseline=baseline is not None)
    if baseline is not None:
        bst = open_store(baseline, rig=rig, progress=lambda w: say(0.55, w))
        b = compare_one(bst, card, use_card_pair=use_card_pair, max_speed_spread=max_speed_spread,
                        progress=sub(0.55, 0.85))
        add_baseline(c, b)
    if write:
        outdir = Path(out) if out is not None else st.path / f"compare_{card.name}"
        say(0.88, "report")
        inside = outdir.resolve().is_relative_to(st.path.resolve())      # writing into the store: its lock
        with target_lock(st.path) if inside else contextlib.nullcontext():
            write_outputs(c, outdir, spawn=spawn)
    c.timings["total_s"] = time.perf_counter() - t_all
    say(1.0, "done")
    return c


def write_outputs(c: Comparison, outdir: str | Path, *, spawn: bool = False) -> dict[str, str]:
    """comparison.json, report.html and compare.rrd into ``outdir`` (each written atomically)."""
    from rigpipe.report.html import write_report
    from rigpipe.viz.compare_rerun import write_rrd

    outdir = Path(outdir)
    outdir.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    c.outputs = {"json": str(outdir / "comparison.json"), "report": str(outdir / "report.html"),
                 "rrd": str(outdir / "compare.rrd")}
    write_rrd(c, outdir / "compare.rrd", spawn=spawn)
    t1 = time.perf_counter()
    write_report(c, outdir / "report.html")
    t2 = time.perf_counter()
    c.timings["rrd_s"] = t1 - t0
    c.timings["report_s"] = t2 - t1
    atomic_write_text(outdir / "comparison.json", json.dumps(c.to_dict(), indent=1, allow_nan=False))
    return c.outputs

