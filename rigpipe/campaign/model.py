"""The model beside the campaign (``--model CARD``): each recording's store through compare's model
path (:func:`rigpipe.compare.run.compare_one`: the card simulated at the recording's measured
speed and torque, with its gear pair and modifications, its sensor models sent through the store's
own processing chain). The simulated metrics become ``model_<signal>_<metric>`` columns."""
from __future__ import annotations

from pathlib import Path

from rigpipe.errors import InputError


def model_job(job: dict) -> dict:
    """``job``: store, card (name or path), use_card_pair. Returns ``{"store", "columns", "error"}``;
    one recording the model cannot be compared with (a run-up, another gear pair) gives an error
    line, never an exception."""
    import json

    from rigpipe.compare.run import compare_one, quantity_of
    from rigpipe.dynamics.cards import load_card
    from rigpipe.store import Store

    out = {"store": job["store"], "columns": {}, "error": ""}
    try:
        st = Store.open(job["store"])
        names = json.loads(st.file("metrics.json").read_text()).get("signals", {}) \
            if st.file("metrics.json").is_file() else {}
        by_quantity = {q[0]: n for n in names if (q := quantity_of(n)) is not None}
        c = compare_one(st, load_card(job["card"]), use_card_pair=bool(job.get("use_card_pair")))
        for r in c.rows:
            sig = by_quantity.get(r.quantity)
            if sig is not None:
                out["columns"][f"model_{sig}_{r.metric}"] = float(r.simulated)
    except InputError as exc:
        out["error"] = " ".join(str(exc).split())
    except Exception as exc:  # noqa: BLE001 - the model of one recording must not stop the campaign
        out["error"] = f"internal error: {type(exc).__name__}: {exc}"
    return out


def model_columns(stores: list[str], card: str | Path, executor, *, use_card_pair: bool = False,
                  progress=None) -> dict[str, dict]:
    """store -> ``{"columns": {...}, "error": str}`` for each store, on ``executor``."""
    jobs = [{"store": s, "card": str(card), "use_card_pair": use_card_pair} for s in stores]
    return {r["store"]: r for r in executor.map(model_job, jobs, progress=progress)} if jobs else {}
