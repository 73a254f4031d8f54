"""Measurement vs bundled model, like with like (``rigpipe compare``).

- :mod:`rigpipe.compare.table` — the comparison tables (side by side, effect of a change).
- :mod:`rigpipe.compare.operating` — the measured operating point.
- :mod:`rigpipe.compare.sensors` — what each rig sensor would see of a simulation.
- :mod:`rigpipe.compare.run` — the model at the operating point through the identical chain, the tables (`compare_one`, `compare_store`, `add_baseline`).

The whole job (ingest a recording, write comparison.json, report.html, compare.rrd) is
:func:`rigpipe.compare_api.compare`, one layer up.
"""
from rigpipe.compare.table import Comparison, EffectRow, MetricRow, Tolerance

__all__ = ["Comparison", "EffectRow", "MetricRow", "Tolerance"]
