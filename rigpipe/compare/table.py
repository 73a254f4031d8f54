"""The comparison tables: measured next to simulated, and the effect of a change.

Pure data and arithmetic, no I/O. :func:`rigpipe.compare.run.compare_one` fills a
:class:`Comparison`; the CLI, the HTML report and the Rerun recording only read it.

Definitions (used in every table, the report and ``comparison.json``):

- ratio = measured / simulated
- relative difference = (measured - simulated) / \\|simulated\\|
- effect of a change (seed 003, "Experimental Setup and
  Validation": RMS 15.96 -> 7.13 m/s^2 is "a reduction of 55.3 %"):
  change = (value_after - value_before) / \\|value_before\\|, in percent.
"""
from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field
from typing import Any, Iterable, Mapping

import numpy as np

from rigpipe.errors import InputError

#: Human names and the order of the quantities in every table.
QUANTITY_LABELS: dict[str, str] = {
    "loa_acc": "LOA acceleration",
    "te": "Transmission error",
    "axial_disp": "Axial displacement",
    "axial_acc": "Axial acceleration",
    "axial_short": "Axial displacement, short period",
    "axial_long": "Axial displacement, long period",
}
#: Metric names in table order with their labels. ``h<k>_amp`` / ``h<k>_freq`` follow.
METRIC_LABELS: dict[str, str] = {
    "rms": "RMS",
    "p2p": "peak-to-peak",
    "kurtosis": "kurtosis",
    "crest": "crest factor",
}
DIMENSIONLESS = {"kurtosis", "crest"}


def quantity_label(q: str) -> str:
    if q in QUANTITY_LABELS:
        return QUANTITY_LABELS[q]
    if q.startswith("acc:"):
        return f"Accelerometer {q[4:]}"
    return q


#: run-up resonance metrics (rigpipe.compare.runup): ``<order>_res[<n>]_<what>``, e.g. ``mesh1_res_speed``
RESONANCE_METRIC = r"^([a-z]+\d+)_res(\d*)_(speed|amp)$"
RESONANCE_LABELS = {"speed": "resonance speed", "amp": "resonance amplitude"}


def metric_label(m: str) -> str:
    if m in METRIC_LABELS:
        return METRIC_LABELS[m]
    import re

    rm = re.match(RESONANCE_METRIC, m)
    if rm:
        return f"{rm.group(1)} {RESONANCE_LABELS[rm.group(3)]}{f' {rm.group(2)}' if rm.group(2) else ''}"
    if m.startswith("h") and "_" in m:
        k, what = m[1:].split("_", 1)
        return f"mesh harmonic {k} {'amplitude' if what == 'amp' else 'frequency'}"
    return m


def quantity_order(q: str) -> tuple[int, str]:
    """Sort key of a quantity in every table (LOA acceleration, TE, axial, then accelerometers)."""
    return _sort_key(q)


def _sort_key(q: str) -> tuple[int, str]:
    order = list(QUANTITY_LABELS)
    if q in order:
        return (order.index(q), q)
    return (len(order), q)


def _metric_sort_key(m: str) -> tuple[int, int, str]:
    order = list(METRIC_LABELS)
    if m in order:
        return (0, order.index(m), m)
    if m.startswith("h") and "_" in m:
        k, what = m[1:].split("_", 1)
        try:
            return (1, int(k) * 2 + (what == "freq"), m)
        except ValueError:
            pass
    return (2, 0, m)


# --------------------------------------------------------------------------- tolerances
@dataclass(frozen=True)
class Tolerance:
    """Acceptance band of one metric, as a model card states it.

    Any combination may be given; all given bounds must hold.

    Attributes
    ----------
    rel : float or None
        \\|measured - simulated\\| <= rel * \\|simulated\\|.
    abs : float or None
        \\|measured - simulated\\| <= abs (in the metric's unit).
    ratio : (lo, hi) or None
        lo <= measured / simulated <= hi.
    """

    rel: float | None = None
    abs: float | None = None
    ratio: tuple[float, float] | None = None

    def check(self, measured: float, simulated: float) -> bool | None:
        """True/False, or None when the numbers do not allow a verdict (NaN)."""
        if not (math.isfinite(measured) and math.isfinite(simulated)):
            return None
        ok = True
        if self.abs is not None:
            ok &= abs(measured - simulated) <= self.abs
        if self.rel is not None:
            ok &= abs(measured - simulated) <= self.rel * abs(simulated)
        if self.ratio is not None:
            if simulated == 0:
                return None
            r = measured / simulated
            ok &= self.ratio[0] <= r <= self.ratio[1]
        return bool(ok)

    def describe(self) -> str:
        parts = []
        if self.rel is not None:
            parts.append(f"±{100 * self.rel:g} %")
        if self.abs is not None:
            parts.append(f"±{self.abs:g}")
        if self.ratio is not None:
            parts.append(f"ratio {self.ratio[0]:g}–{self.ratio[1]:g}")
        return ", ".join(parts) or "—"

    @classmethod
    def parse(cls, spec: Any, where: str) -> "Tolerance":
        """A number (relative tolerance) or a table with ``rel``/``abs``/``ratio``
        (also ``rel_pct``, ``ratio_min``/``ratio_max``)."""
        if isinstance(spec, bool):
            raise InputError(f"{where}: tolerance must be a number or a table, got {spec!r}")
        if isinstance(spec, (int, float)):
            return cls(rel=float(spec))
        if isinstance(spec, Tolerance):
            return spec
        if not isinstance(spec, Mapping):
            raise InputError(f"{where}: tolerance must be a number or a table, got {spec!r}")
        known = {"rel", "rel_pct", "abs", "ratio", "ratio_min", "ratio_max"}
        bad = set(spec) - known
        if bad:
            raise InputError(f"{where}: unknown tolerance key(s) {sorted(bad)} (known: {sorted(known)})")
        rel = spec.get("rel")
        if "rel_pct" in spec:
            rel = float(spec["rel_pct"]) / 100.0
        ratio = spec.get("ratio")
        if ratio is None and ("ratio_min" in spec or "ratio_max" in spec):
            ratio = (float(spec.get("ratio_min", 0.0)), float(spec.get("ratio_max", math.inf)))
        if ratio is not None:
            if len(ratio) != 2 or float(ratio[0]) > float(ratio[1]):
                raise InputError(f"{where}.ratio: expected [low, high] with low <= high, got {ratio!r}")
            ratio = (float(ratio[0]), float(ratio[1]))
        return cls(rel=None if rel is None else float(rel),
                   abs=None if spec.get("abs") is None else float(spec["abs"]),
                   ratio=ratio)


#: Quantity names a card may use for ours (a card speaks of the model's outputs).
QUANTITY_ALIASES = {"dte": "te", "loa": "loa_acc", "axial": "axial_disp", "z_p": "axial_disp",
                    "transmission_error": "te", "loa_acceleration": "loa_acc",
                    "axial_displacement": "axial_disp", "axial_acceleration": "axial_acc"}


def parse_tolerances(tol: Mapping[str, Any] | None, where: str = "card.tolerances"
                     ) -> tuple[dict[tuple[str, str], Tolerance], dict[str, float]]:
    """Normalise a card's tolerance table.

    Returns ``(metric_tolerances, effect_tolerances_pp)``:

    - ``{(quantity, metric): Tolerance}`` for measured-vs-simulated rows;
    - ``{"quantity.metric": pp}`` for the effect of a change (key suffix ``_change``
      or ``.change``; the value is the allowed |measured change − simulated change|
      as a fraction, returned in percentage points).

    Accepted forms (mixable)::

        {"loa_acc": {"rms": 0.3, "h1_amp": {"ratio": [0.5, 2.0]}}}   # nested
        {"loa_acc.rms": 0.3}                                         # dotted
        {"loa_acc_rms": 3.0, "loa_acc_rms_change": 0.15}             # flat (sims/*.toml)

    A number is a relative tolerance: abs(measured − simulated) <= tol·abs(simulated).
    A bare quantity name (``axial_displacement = 0.5``) is a tolerance on its RMS.
    ``quantity`` may be ``*`` (any quantity) or a card alias (``dte`` = ``te``). A metric
    ``h*_amp`` applies to every mesh harmonic's amplitude.
    """
    out: dict[tuple[str, str], Tolerance] = {}
    eff: dict[str, float] = {}
    if not tol:
        return out, eff
    metric_names = list(METRIC_LABELS) + ["h*_amp", "h*_freq", "res_speed", "res_amp"]
    tol_keys = {"rel", "rel_pct", "abs", "ratio", "ratio_min", "ratio_max"}

    def split(key: str) -> tuple[str, str] | None:
        if "." in key:
            q, m = key.split(".", 1)
            return QUANTITY_ALIASES.get(q, q), m
        for m in sorted(metric_names, key=len, reverse=True):
            if key.endswith("_" + m):
                q = key[: -len(m) - 1]
                return QUANTITY_ALIASES.get(q, q), m
        import re

        mm = re.match(r"^(.*)_(h\d+_(?:amp|freq))$", key)
        if mm:
            return QUANTITY_ALIASES.get(mm.group(1), mm.group(1)), mm.group(2)
        return None

    for key, val in tol.items():
        if isinstance(val, Mapping) and not (set(val) & tol_keys) and "." not in key:
            q = QUANTITY_ALIASES.get(key, key)
            for m, v in val.items():
                if m.endswith("_change") or m == "change":
                    continue
                out[(q, m)] = Tolerance.parse(v, f"{where}.{key}.{m}")
            continue
        change = key.endswith("_change") or key.endswith(".change")
        base = key[: -len("_change")] if change else key
        qm = split(base)
        if qm is None and QUANTITY_ALIASES.get(base, base) in QUANTITY_LABELS:
            qm = (QUANTITY_ALIASES.get(base, base), "rms")      # a bare quantity: its RMS
        if qm is None:
            raise InputError(f"{where}.{key}: cannot tell quantity and metric apart "
                             "(write it as 'quantity.metric', e.g. 'loa_acc.rms')")
        if change:
            if isinstance(val, bool) or not isinstance(val, (int, float)) or not val > 0:
                raise InputError(f"{where}.{key}: must be a positive number (allowed change difference, fraction)")
            eff[f"{qm[0]}.{qm[1]}"] = 100.0 * float(val)
        else:
            out[qm] = Tolerance.parse(val, f"{where}.{key}")
    return out, eff


def lookup_tolerance(tols: Mapping[tuple[str, str], Tolerance], quantity: str, metric: str) -> Tolerance | None:
    """Most specific tolerance for (quantity, metric), or None."""
    import re

    generic = metric
    rm = re.match(RESONANCE_METRIC, metric)
    if rm:                             # a run-up resonance of any order: <quantity>.res_speed / res_amp
        generic = f"res_{rm.group(3)}"
    elif metric.startswith("h") and "_" in metric:
        generic = "h*_" + metric.split("_", 1)[1]
    for key in ((quantity, metric), (quantity, generic), ("*", metric), ("*", generic)):
        if key in tols:
            return tols[key]
    if quantity.startswith("acc:"):
        for key in (("acc", metric), ("acc", generic)):
            if key in tols:
                return tols[key]
    return None


# --------------------------------------------------------------------------- rows
def ratio(measured: float, simulated: float) -> float:
    """measured / simulated (NaN when simulated is 0 or either is NaN)."""
    if not (math.isfinite(measured) and math.isfinite(simulated)) or simulated == 0:
        return math.nan
    return measured / simulated


def rel_diff(measured: float, simulated: float) -> float:
    """(measured - simulated) / |simulated| (NaN when simulated is 0)."""
    if not (math.isfinite(measured) and math.isfinite(simulated)) or simulated == 0:
        return math.nan
    return (measured - simulated) / abs(simulated)


def relative_change(before: float, after: float) -> float:
    """(after - before) / |before| — seed 003's "reduction of 55.3 %" is -0.553."""
    if not (math.isfinite(before) and math.isfinite(after)) or before == 0:
        return math.nan
    return (after - before) / abs(before)


@dataclass
class MetricRow:
    """One metric of one quantity, measured next to simulated."""

    quantity: str
    metric: str
    unit: str
    measured: float
    simulated: float
    tolerance: Tolerance | None = None

    @property
    def ratio(self) -> float:
        return ratio(self.measured, self.simulated)

    @property
    def rel_diff(self) -> float:
        return rel_diff(self.measured, self.simulated)

    @property
    def passed(self) -> bool | None:
        return None if self.tolerance is None else self.tolerance.check(self.measured, self.simulated)

    def to_dict(self) -> dict:
        return {
            "quantity": self.quantity, "metric": self.metric, "unit": self.unit,
            "measured": _num(self.measured), "simulated": _num(self.simulated),
            "ratio": _num(self.ratio), "rel_diff": _num(self.rel_diff),
            "tolerance": None if self.tolerance is None else asdict(self.tolerance),
            "passed": self.passed,
        }


@dataclass
class EffectRow:
    """The effect of a change (baseline -> this recording) on one metric, measured and simulated.

    Seed 003's table has this form: RMS LOA acceleration simulated 4.46 -> 2.09 m/s^2
    (-53.2 %), measured 15.96 -> 7.13 m/s^2 (-55.3 %).
    """

    quantity: str
    metric: str
    unit: str
    measured_before: float
    measured_after: float
    simulated_before: float
    simulated_after: float
    tolerance_pp: float | None = None  # allowed |measured change - simulated change|, percentage points

    @property
    def measured_change(self) -> float:
        return relative_change(self.measured_before, self.measured_after)

    @property
    def simulated_change(self) -> float:
        return relative_change(self.simulated_before, self.simulated_after)

    @property
    def difference_pp(self) -> float:
        """measured change - simulated change, in percentage points."""
        return 100.0 * (self.measured_change - self.simulated_change)

    @property
    def same_direction(self) -> bool | None:
        a, b = self.measured_change, self.simulated_change
        if not (math.isfinite(a) and math.isfinite(b)):
            return None
        return (a > 0) == (b > 0) or (a == 0 and b == 0)

    @property
    def passed(self) -> bool | None:
        if self.tolerance_pp is None or not math.isfinite(self.difference_pp):
            return None
        return abs(self.difference_pp) <= self.tolerance_pp

    def to_dict(self) -> dict:
        return {
            "quantity": self.quantity, "metric": self.metric, "unit": self.unit,
            "measured_before": _num(self.measured_before), "measured_after": _num(self.measured_after),
            "measured_change": _num(self.measured_change),
            "simulated_before": _num(self.simulated_before), "simulated_after": _num(self.simulated_after),
            "simulated_change": _num(self.simulated_change),
            "difference_pp": _num(self.difference_pp), "same_direction": self.same_direction,
            "tolerance_pp": self.tolerance_pp, "passed": self.passed,
        }


def _num(x: float) -> float | None:
    x = float(x)
    return x if math.isfinite(x) else None


def metric_rows(quantity: str, unit: str, measured: Mapping[str, float], simulated: Mapping[str, float],
                tolerances: Mapping[tuple[str, str], Tolerance] | None = None) -> list[MetricRow]:
    """Side-by-side rows for the metrics both sides have, in table order.

    Frequencies (``h<k>_freq``) are in Hz; amplitudes carry the quantity's unit;
    kurtosis and crest factor are dimensionless.
    """
    tolerances = tolerances or {}
    common = sorted(set(measured) & set(simulated), key=_metric_sort_key)
    rows = []
    for m in common:
        u = "" if m in DIMENSIONLESS else ("Hz" if m.endswith("_freq") else unit)
        rows.append(MetricRow(quantity, m, u, float(measured[m]), float(simulated[m]),
                              lookup_tolerance(tolerances, quantity, m)))
    return rows


def sort_rows(rows: Iterable[MetricRow]) -> list[MetricRow]:
    """Rows in table order: LOA acceleration, TE, axial, accelerometers; metrics in their order."""
    return sorted(rows, key=lambda r: (_sort_key(r.quantity), _metric_sort_key(r.metric)))


def effect_rows(current: Iterable[MetricRow], baseline: Iterable[MetricRow],
                metrics: Iterable[str] = ("rms", "p2p", "kurtosis", "crest", "h1_amp", "h2_amp", "h3_amp"),
                tolerance_pp: Mapping[str, float] | float | None = None) -> list[EffectRow]:
    """Effect of the change baseline -> current, per (quantity, metric) present in both.

    Parameters
    ----------
    current, baseline : metric rows of the two comparisons (same model card).
    metrics : which metrics to tabulate.
    tolerance_pp : allowed |measured change - simulated change| in percentage points,
        one number or per ``"quantity.metric"``.
    """
    wanted = set(metrics)
    base = {(r.quantity, r.metric): r for r in baseline}
    out = []
    for r in current:
        if r.metric not in wanted or (r.quantity, r.metric) not in base:
            continue
        b = base[(r.quantity, r.metric)]
        if isinstance(tolerance_pp, Mapping):
            tol = tolerance_pp.get(f"{r.quantity}.{r.metric}", tolerance_pp.get(f"*.{r.metric}"))
        else:
            tol = tolerance_pp
        out.append(EffectRow(r.quantity, r.metric, r.unit, b.measured, r.measured, b.simulated, r.simulated,
                             None if tol is None else float(tol)))
    out.sort(key=lambda e: (_sort_key(e.quantity), _metric_sort_key(e.metric)))
    return out


# --------------------------------------------------------------------------- the whole comparison
@dataclass
class SignalPair:
    """One comparable quantity, measured and simulated, on a common time base (for plots and Rerun).

    Time series are the analysis window, trimmed to the same length and started at 0; spectra
    are single-sided amplitude spectra on the same frequency grid (same window, same resolution).
    """

    quantity: str
    unit: str
    t: np.ndarray
    measured: np.ndarray
    simulated: np.ndarray
    freq: np.ndarray
    amp_measured: np.ndarray
    amp_simulated: np.ndarray
    mesh_frequency_hz: float = math.nan
    band_hz: float = math.nan          # upper frequency of interest (the chain's cut-off), for plots
    peaks_measured: list[tuple[float, float]] = field(default_factory=list)
    peaks_simulated: list[tuple[float, float]] = field(default_factory=list)
    revolution_hz: float = math.nan    # rotation frequency of the slower shaft (time plots span a few turns)
    revolution_shaft: str = ""         # which shaft that is ("pinion", "gear")
    peak_match_hz: float = math.nan    # measured and simulated peaks closer than this are one peak

    def matched_peaks(self) -> list["PeakMatch"]:
        """The dominant peaks of both sides paired by frequency (:func:`match_peaks`)."""
        tol = self.peak_match_hz
        if not (math.isfinite(tol) and tol > 0):
            f = np.asarray(self.freq)
            tol = 2.0 * float(f[1] - f[0]) if f.size > 1 else 0.0
        return match_peaks(self.peaks_measured, self.peaks_simulated, tol)


@dataclass(frozen=True)
class PeakMatch:
    """One row of the dominant-peaks table: a measured and a simulated peak at the same
    frequency (within the tolerance), or one side alone (the other side NaN)."""

    f_measured: float
    a_measured: float
    f_simulated: float
    a_simulated: float

    @property
    def frequency(self) -> float:
        return self.f_measured if math.isfinite(self.f_measured) else self.f_simulated

    @property
    def kind(self) -> str:
        fm, fs_ = math.isfinite(self.f_measured), math.isfinite(self.f_simulated)
        return "both" if fm and fs_ else ("measured only" if fm else "simulated only")

    def to_dict(self) -> dict:
        return {"f_measured_hz": _num(self.f_measured), "amp_measured": _num(self.a_measured),
                "f_simulated_hz": _num(self.f_simulated), "amp_simulated": _num(self.a_simulated),
                "kind": self.kind}


def match_peaks(measured: Iterable[tuple[float, float]], simulated: Iterable[tuple[float, float]],
                tol_hz: float) -> list[PeakMatch]:
    """Pair measured and simulated peaks by frequency: nearest pairs first, each peak used
    once, only when ``|f_m − f_s| <= tol_hz``; the rest listed alone. Sorted by frequency.

    A peak is never put next to one at an unrelated frequency (before issue 11 the report
    paired them by rank: 16.67 Hz measured against 1567 Hz simulated).
    """
    m = [(float(f), float(a)) for f, a in measured]
    s = [(float(f), float(a)) for f, a in simulated]
    cand = sorted((abs(fm - fs_), i, j) for i, (fm, _) in enumerate(m) for j, (fs_, _) in enumerate(s)
                  if abs(fm - fs_) <= tol_hz)
    used_m: set[int] = set()
    used_s: set[int] = set()
    out = []
    for _, i, j in cand:
        if i in used_m or j in used_s:
            continue
        used_m.add(i)
        used_s.add(j)
        out.append(PeakMatch(m[i][0], m[i][1], s[j][0], s[j][1]))
    out += [PeakMatch(f, a, math.nan, math.nan) for i, (f, a) in enumerate(m) if i not in used_m]
    out += [PeakMatch(math.nan, math.nan, f, a) for j, (f, a) in enumerate(s) if j not in used_s]
    return sorted(out, key=lambda p: p.frequency)


@dataclass
class Comparison:
    """Everything ``rigpipe compare`` found. Built by :func:`rigpipe.compare.run.compare_one` (or `compare_runup`)."""

    recording: str
    model: dict                       # name, kind, title, sources, tolerances (as given), validity, pair_source
    operating_point: dict             # pinion_speed_rpm, pinion_torque_Nm, torque_source, speed_spread, ...
    processing_chain: dict
    rows: list[MetricRow] = field(default_factory=list)
    signals: dict[str, SignalPair] = field(default_factory=dict)
    not_compared: list[tuple[str, str]] = field(default_factory=list)   # (what, why)
    warnings: list[str] = field(default_factory=list)
    baseline: "Comparison | None" = None
    effects: list[EffectRow] = field(default_factory=list)
    versions: dict[str, str] = field(default_factory=dict)
    inputs: dict[str, str] = field(default_factory=dict)                # path -> sha256
    simulation: dict = field(default_factory=dict)                      # duration, settle, solver meta
    outputs: dict[str, str] = field(default_factory=dict)               # report, rrd, json paths
    timings: dict[str, float] = field(default_factory=dict)
    noise: dict[str, dict] = field(default_factory=dict)              # quantity -> measured noise floor, SNR
    runup: dict = field(default_factory=dict)                         # run-up: cuts, resonances (compare.runup)
    runup_rows: list[MetricRow] = field(default_factory=list)         # resonances measured vs simulated

    # ------------------------------------------------------------------ queries
    def quantities(self) -> list[str]:
        return sorted({r.quantity for r in self.rows}, key=_sort_key)

    def row(self, quantity: str, metric: str) -> MetricRow:
        for r in self.rows:
            if r.quantity == quantity and r.metric == metric:
                return r
        raise KeyError((quantity, metric))

    def judged_tables(self) -> dict[str, list]:
        """Every table whose rows carry a verdict, by :data:`VERDICT_TABLES` key: this
        recording's metrics, the effect of the change and the baseline's own metrics."""
        t: dict[str, list] = {"metrics": list(self.rows)}
        if self.effects:
            t["effects"] = list(self.effects)
        if self.baseline is not None:
            t["baseline_metrics"] = list(self.baseline.rows)
        if self.runup_rows:
            t["runup"] = list(self.runup_rows)
        return t

    @property
    def verdict(self) -> dict:
        """The one verdict of the comparison (:func:`compute_verdict`): the terminal,
        ``comparison.json``, the HTML header, the Rerun document and the exit code read it."""
        return compute_verdict(self)

    def to_dict(self) -> dict:
        """The content of ``comparison.json`` (no sample arrays; the .rrd holds those)."""
        d = {
            "recording": self.recording,
            "model": _jsonable(self.model),
            "operating_point": _jsonable(self.operating_point),
            "processing_chain": _jsonable(self.processing_chain),
            "rows": [r.to_dict() for r in self.rows],
            "peaks": {q: {"measured": [[float(f), float(a)] for f, a in s.peaks_measured],
                          "simulated": [[float(f), float(a)] for f, a in s.peaks_simulated],
                          "matched": [p.to_dict() for p in s.matched_peaks()],
                          "match_tolerance_hz": _num(s.peak_match_hz),
                          "mesh_frequency_hz": _num(s.mesh_frequency_hz)}
                      for q, s in self.signals.items()},
            "not_compared": [{"what": w, "why": y} for w, y in self.not_compared],
            "warnings": list(self.warnings),
            "verdict": self.verdict,
            "effects": [e.to_dict() for e in self.effects],
            "baseline": None if self.baseline is None else self.baseline.to_dict(),
            "versions": dict(self.versions),
            "inputs": dict(self.inputs),
            "simulation": _jsonable(self.simulation),
            "noise": _jsonable(self.noise),
            "outputs": dict(self.outputs),
            "timings_s": {k: round(v, 4) for k, v in self.timings.items()},
        }
        if self.runup:
            from rigpipe.compare.runup import runup_json

            d["runup"] = runup_json(self)
            d["runup_rows"] = [r.to_dict() for r in self.runup_rows]
        return d


#: The judged tables (key -> title), in the order every output lists them.
VERDICT_TABLES: dict[str, str] = {
    "metrics": "measured vs simulated",
    "effects": "effect of the change",
    "baseline_metrics": "baseline: measured vs simulated",
    "runup": "run-up resonances",
}
#: ``rigpipe compare``'s exit code when at least one judged row is outside its tolerance.
EXIT_TOLERANCE_FAILED = 3


def row_outcome(row: "MetricRow | EffectRow") -> str:
    """``pass``, ``fail``, ``untested`` (no tolerance) or ``undecided`` (a tolerance, but the
    numbers allow no verdict: NaN, or a ratio bound against a simulated 0)."""
    p = row.passed
    if p is not None:
        return "pass" if p else "fail"
    has_tol = row.tolerance is not None if isinstance(row, MetricRow) else row.tolerance_pp is not None
    return "undecided" if has_tol else "untested"


def describe_failure(table: str, row: "MetricRow | EffectRow") -> str:
    """One line naming a failed row, its numbers and the tolerance it broke."""
    name = f"{quantity_label(row.quantity)} {metric_label(row.metric)}"
    if isinstance(row, EffectRow):
        return (f"{VERDICT_TABLES[table]}: {name} changed {pct(row.measured_change)} measured, "
                f"{pct(row.simulated_change)} simulated: {row.difference_pp:+.1f} pp "
                f"(tolerance ±{row.tolerance_pp:g} pp)")
    mv, u = display(row.measured, row.unit)
    sv, _ = display(row.simulated, row.unit)
    u = f" {u}" if u else ""
    return (f"{VERDICT_TABLES[table]}: {name} measured {fmt(mv)}{u}, simulated {fmt(sv)}{u} "
            f"(rel. diff. {pct(row.rel_diff)}, ratio {fmt(row.ratio, 3)}; tolerance {row.tolerance.describe()})")


def compute_verdict(c: "Comparison") -> dict:
    """The verdict over every judged row of every table (:meth:`Comparison.judged_tables`).

    Returns ``{"pass", "fail", "untested", "undecided", "judged", "ok", "exit_code",
    "tables": {key: {"title", "pass", "fail", "untested", "undecided"}}, "failed": [...]}``:
    ``judged`` = pass + fail; ``ok`` = no fail; ``exit_code`` = 0, or
    :data:`EXIT_TOLERANCE_FAILED` when a row failed; ``failed`` = one line per failed row
    (:func:`describe_failure`), in table order.
    """
    keys = ("pass", "fail", "untested", "undecided")
    total = dict.fromkeys(keys, 0)
    tables: dict[str, dict] = {}
    failed: list[str] = []
    for key, rows in c.judged_tables().items():
        t = {"title": VERDICT_TABLES[key], **dict.fromkeys(keys, 0)}
        for r in rows:
            o = row_outcome(r)
            t[o] += 1
            total[o] += 1
            if o == "fail":
                failed.append(describe_failure(key, r))
        tables[key] = t
    return {**total, "judged": total["pass"] + total["fail"], "ok": total["fail"] == 0,
            "exit_code": EXIT_TOLERANCE_FAILED if total["fail"] else 0, "tables": tables, "failed": failed}


def verdict_summary(v: Mapping) -> str:
    """One line: the verdict and its count per table (the terminal, the report header, Rerun)."""
    per = ", ".join(f"{t['title']} {t['pass']}/{t['pass'] + t['fail']}" for t in v["tables"].values()
                    if t["pass"] + t["fail"])
    extra = f"; {v['untested']} row(s) without tolerance"
    if v["undecided"]:
        extra += f"; {v['undecided']} with a tolerance but no verdict (NaN)"
    if v["judged"] == 0:
        return "no row has a tolerance: nothing judged" + extra
    head = (f"FAIL: {v['fail']} of {v['judged']} judged rows outside tolerance" if v["fail"]
            else f"PASS: all {v['judged']} judged rows within tolerance")
    return f"{head} (within tolerance: {per}){extra}"


def _jsonable(x: Any) -> Any:
    if isinstance(x, Mapping):
        return {str(k): _jsonable(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_jsonable(v) for v in x]
    if isinstance(x, np.ndarray):
        return [_jsonable(v) for v in x.tolist()]
    if isinstance(x, (np.floating, float)):
        return _num(float(x))
    if isinstance(x, (np.integer,)):
        return int(x)
    if isinstance(x, (str, int, bool)) or x is None:
        return x
    if hasattr(x, "__dataclass_fields__"):
        return _jsonable(asdict(x))
    return str(x)


# --------------------------------------------------------------------------- text rendering
def fmt(x: float, digits: int = 4) -> str:
    """Compact number for tables: 4 significant digits, '—' for NaN."""
    if x is None or not math.isfinite(x):
        return "—"
    if x == 0:
        return "0"
    a = abs(x)
    if 1e-3 <= a < 1e5:
        return f"{x:.{digits}g}"
    return f"{x:.{digits - 1}e}"


def pct(x: float, digits: int = 1) -> str:
    if x is None or not math.isfinite(x):
        return "—"
    return f"{100 * x:+.{digits}f} %"


def verdict_text(p: bool | None) -> str:
    return "—" if p is None else ("pass" if p else "FAIL")


def display(x: float, unit: str) -> tuple[float, str]:
    """A value in the unit tables show it in: lengths in µm (TE, axial motion), the rest as is."""
    if unit == "m":
        return x * 1e6, "µm"
    return x, unit


def rows_table(rows: Iterable[MetricRow]) -> tuple[list[str], list[list[str]]]:
    """Header and cells of the side-by-side table (for text, markdown, HTML)."""
    head = ["quantity", "metric", "unit", "measured", "simulated", "meas/sim", "rel. diff", "tolerance", "verdict"]
    cells = []
    for r in rows:
        mv, u = display(r.measured, r.unit)
        sv, _ = display(r.simulated, r.unit)
        cells.append([quantity_label(r.quantity), metric_label(r.metric), u, fmt(mv), fmt(sv),
                      fmt(r.ratio, 3), pct(r.rel_diff), r.tolerance.describe() if r.tolerance else "—",
                      verdict_text(r.passed)])
    return head, cells


#: Metrics shown in the effect tables of the report and the terminal (comparison.json has all;
#: a row with a tolerance is always shown, see :func:`shown`).
EFFECT_METRICS = ("rms", "h1_amp", "h2_amp", "h3_amp")


def shown(row: "MetricRow | EffectRow", metrics: Iterable[str] | None) -> bool:
    """Whether a compact table lists ``row``: its metric is one of ``metrics`` (None: all), or
    it is judged (has a tolerance) — a verdict is never counted on a row nobody can see."""
    return metrics is None or row.metric in set(metrics) or row_outcome(row) != "untested"


def effects_table(effects: Iterable[EffectRow], metrics: Iterable[str] | None = EFFECT_METRICS
                  ) -> tuple[list[str], list[list[str]]]:
    """Seed 003's table form: before -> after and the change, measured and simulated."""
    head = ["quantity", "metric", "measured: before → after", "change", "simulated: before → after", "change",
            "meas. − sim.", "verdict"]
    cells = []
    for e in effects:
        if not shown(e, metrics):
            continue
        mb, u = display(e.measured_before, e.unit)
        ma, _ = display(e.measured_after, e.unit)
        sb, _ = display(e.simulated_before, e.unit)
        sa, _ = display(e.simulated_after, e.unit)
        cells.append([quantity_label(e.quantity), metric_label(e.metric) + (f" [{u}]" if u else ""),
                      f"{fmt(mb)} → {fmt(ma)}", pct(e.measured_change), f"{fmt(sb)} → {fmt(sa)}",
                      pct(e.simulated_change),
                      "—" if not math.isfinite(e.difference_pp) else f"{e.difference_pp:+.1f} pp",
                      verdict_text(e.passed)])
    return head, cells


def markdown_table(head: list[str], cells: list[list[str]]) -> str:
    lines = ["| " + " | ".join(head) + " |", "|" + "|".join("---" for _ in head) + "|"]
    lines += ["| " + " | ".join(c) + " |" for c in cells]
    return "\n".join(lines)


def comparison_markdown(c: Comparison) -> str:
    """The whole comparison as a markdown document (Rerun text document, README)."""
    op = c.operating_point
    out = [f"# {c.recording} vs model {c.model.get('name', '?')}", "",
           f"Operating point: {fmt(op.get('pinion_speed_rpm', math.nan))} rpm pinion, "
           f"{fmt(op.get('pinion_torque_Nm', math.nan))} N·m pinion torque ({op.get('torque_source', '?')}).", ""]
    v = c.verdict
    out += ["## Verdict", "", f"**{verdict_summary(v)}**", ""] + [f"- FAIL {f}" for f in v["failed"]]
    out += [""] if v["failed"] else []
    if c.effects:
        out += ["## Effect of the change (baseline → this recording)", "", markdown_table(*effects_table(c.effects)), ""]
    out += ["## Measured vs simulated", "", markdown_table(*rows_table(c.rows)), ""]
    if c.baseline is not None:
        out += ["## Baseline: measured vs simulated", "", markdown_table(*rows_table(c.baseline.rows)), ""]
    if c.not_compared:
        out += ["## Not compared", ""] + [f"- {w}: {y}" for w, y in c.not_compared] + [""]
    if c.warnings:
        out += ["## Warnings", ""] + [f"- {w}" for w in c.warnings] + [""]
    return "\n".join(out)
