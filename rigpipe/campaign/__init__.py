"""``rigpipe campaign``: many recordings, one table (orchestration, beside ``rigpipe.ingest_api``).

>>> from rigpipe.campaign import run                                      # doctest: +SKIP
>>> res = run(["campaign.toml"], workers=2, baseline="unmodified")        # doctest: +SKIP
>>> res.table.groupby("variant")["te_m_rms"].mean()                       # doctest: +SKIP

Modules:

- :mod:`rigpipe.campaign.spec` — the inputs (paths, globs, campaign TOML with conditions) and
  where each store goes;
- :mod:`rigpipe.campaign.execute` — ingest + derive of each recording on :mod:`rigpipe.executor`,
  up-to-date stores skipped, one failure never stopping the others;
- :mod:`rigpipe.campaign.table` — the campaign table (Parquet + CSV);
- :mod:`rigpipe.campaign.model` — the model card's values beside each recording (``--model``);
- :mod:`rigpipe.campaign.report` — effects against a baseline variant and the HTML report.
"""
from __future__ import annotations

import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable

from rigpipe.errors import InputError

__all__ = ["run", "CampaignResult"]


@dataclass
class CampaignResult:
    """What :func:`run` did: the outcomes (one per recording, in campaign order), the table
    (DataFrame), the effects, the written files, timings (s) and the exit code."""

    campaign: Any
    outcomes: list
    table: Any
    effects: list[dict] = field(default_factory=list)
    outputs: dict[str, str] = field(default_factory=dict)
    model_errors: dict[str, str] = field(default_factory=dict)
    timings: dict[str, float] = field(default_factory=dict)
    rewritten: bool = True
    exit_code: int = 0


def output_folder(campaign, out: str | Path | None) -> Path:
    """Where the table and report go: ``out``; else the folder of the (first) campaign TOML; else
    the current folder."""
    if out is not None:
        return Path(out)
    if campaign.sources:
        return Path(campaign.sources[0]).resolve().parent
    return Path.cwd()


def run(inputs: list[str | Path], *, out: str | Path | None = None, workers: int | None = None,
        scheduler: str | None = None, executor=None, baseline: str | None = None, model: str | Path | None = None,
        use_card_pair: bool = False, force: bool = False, report: bool = True,
        progress: Callable[[str, int, int], None] | None = None,
        status: Callable[[int, str, str], None] | None = None) -> CampaignResult:
    """Run a campaign: stores, table, report.

    Parameters
    ----------
    inputs : recordings, globs and campaign TOML files (:func:`rigpipe.campaign.spec.collect`)
    out : folder for the stores (collision-free names) and for the table and report; default:
        stores beside their recordings, table and report beside the campaign TOML (or here)
    workers, scheduler : the executor (:func:`rigpipe.executor.make_executor`), unless ``executor``
    baseline : the variant the others are compared with (default the campaign file's)
    model : a model card (name or path): its values beside each recording and effect
    use_card_pair : simulate the card's own pair where it differs from a recording's
    force : rebuild every store
    report : write the HTML report
    progress : callable(phase, done, total); phases ``recordings`` and ``model``
    status : callable(entry index, recording path, state) per recording while it runs
        (:func:`rigpipe.campaign.execute.run_campaign`)

    Raises
    ------
    InputError
        A bad campaign file (one line naming the file, the entry and the field), an unknown
        baseline variant or model card, an output folder that cannot be written. One recording's
        failure is not raised: it is in its outcome and the exit code.
    """
    from rigpipe.campaign import report as rep
    from rigpipe.campaign import execute as runner
    from rigpipe.campaign import spec, table
    from rigpipe.executor import make_executor

    t0 = time.perf_counter()
    camp = spec.collect(list(inputs))
    spec.assign_stores(camp.entries, out)
    folder = output_folder(camp, out)
    baseline = baseline if baseline is not None else camp.baseline
    variants = sorted({e.variant for e in camp.entries})
    if baseline is not None and baseline not in variants:
        from rigpipe.errors import did_you_mean

        raise InputError(f"--baseline {baseline}: no such variant{did_you_mean(baseline, variants)} "
                         f"(variants: {', '.join(repr(v) for v in variants)})")
    card = None
    if model is not None:
        from rigpipe.dynamics.cards import load_card

        card = load_card(model)                    # an unknown card fails now, not in every worker
    from rigpipe.fsutil import prepare_output

    for p in [folder / "campaign.parquet"] + ([Path(out) / "x"] if out is not None else []):
        prepare_output(p)
    prev_meta, prev_rows = table.read_previous(folder / "campaign.parquet")

    def cached(store: str):
        rows = prev_rows.get(store)
        if not rows:
            return None
        from rigpipe.store import Store

        try:
            stages = Store.open(store).manifest.get("stages") or {}
        except InputError:
            return None
        return rows if rows[0].get("derive_hash") == (stages.get("derive") or {}).get("hash") else None

    own = executor is None
    ex = make_executor(scheduler, workers) if own else executor
    try:
        st_cb = None if status is None else (lambda i, what: status(i, str(camp.entries[i].input), what))
        outcomes = runner.run_campaign(camp, ex, force=force, cached_rows=cached, status=st_cb,
                                       progress=None if progress is None else (lambda d, t: progress("recordings", d, t)))
        t_proc = time.perf_counter()
        rows = table.campaign_rows(camp, outcomes)
        model_errors: dict[str, str] = {}
        if card is not None:
            ok = [o.store for o in outcomes if o.status != "failed" and o.rows and "derive_error" not in o.rows[0]]
            cache = {s: r for s, r in ((r.get("store"), r) for r in prev_meta.get("model_rows", []))
                     if prev_meta.get("model") == str(model)} if prev_meta else {}
            todo = [s for s in ok if not _model_cached(s, cache, outcomes)]
            res = model_columns_for(todo, card, ex, use_card_pair, progress)
            for s in ok:
                if s not in res and s in cache:
                    res[s] = cache[s]
            for r in rows:
                m = res.get(r.get("store"))
                if m is not None and r["row_kind"] == "recording":
                    r.update(m["columns"])
                    if m["error"]:
                        model_errors[r["store"]] = m["error"]
    finally:
        if own and hasattr(ex, "close"):
            ex.close()
    tags = list(dict.fromkeys(k for e in camp.entries for k in e.tags if k != "variant"))
    df = table.frame(rows, tags)
    eff = rep.effects(df, baseline, camp.conditions) if baseline else []
    settings = {"baseline": baseline, "model": None if model is None else str(model), "report": report,
                "conditions": list(camp.conditions), "name": camp.name, "use_card_pair": use_card_pair}
    dig = table.digest(df, settings)
    outputs = {"parquet": str(folder / "campaign.parquet"), "csv": str(folder / "campaign.csv")}
    if report:
        outputs["report"] = str(folder / "campaign.html")
    rewritten = not (prev_meta.get("digest") == dig and all(Path(p).is_file() for p in outputs.values()))
    if rewritten:
        meta = {"digest": dig, "tag_columns": tags + ["variant"], "settings": settings, "model": settings["model"],
                "model_rows": [{"store": s, **m} for s, m in _model_results(rows).items()]}
        table.write_table(df, folder, meta=meta)
        if report:
            html = rep.render_html(df, name=camp.name, baseline=baseline, conditions=camp.conditions,
                                   model=None if card is None else card.name, effect_rows=eff,
                                   settings={k: v for k, v in settings.items() if v not in (None, [], "")})
            rep.write_report(folder / "campaign.html", html)
    t_end = time.perf_counter()
    return CampaignResult(camp, outcomes, df, eff, outputs, model_errors,
                          {"processing_s": t_proc - t0, "total_s": t_end - t0}, rewritten,
                          runner.exit_code(outcomes))


def _model_cached(store: str, cache: dict, outcomes) -> bool:
    """A store's model values can be reused when it was skipped (unchanged) and they are cached."""
    return store in cache and any(o.store == store and o.status == "skipped" for o in outcomes)


def _model_results(rows: list[dict]) -> dict[str, dict]:
    out = {}
    for r in rows:
        if r["row_kind"] == "recording":
            cols = {k: v for k, v in r.items() if k.startswith("model_")}
            if cols:
                out[r["store"]] = {"columns": cols, "error": ""}
    return out


def model_columns_for(stores, card, ex, use_card_pair, progress):
    from rigpipe.campaign.model import model_columns

    if not stores:
        return {}
    return model_columns(stores, card.path, ex, use_card_pair=use_card_pair,
                         progress=None if progress is None else (lambda d, t: progress("model", d, t)))
