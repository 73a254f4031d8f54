"""One look for every matplotlib figure rigpipe writes (``rigpipe plot``, ``sim stiffness --plot``,
``sim run --plot``, ``sim map --plot``, ``sim optimise --plot``): the display unit of each quantity (SI prefix chosen per quantity, not per
value range, so that two plots of TE are always comparable), unit-bearing axis labels, one
figure style, the atomic PNG save and the min–max envelope of long traces (also the compare
report's).

Display units (values are SI inside; only the plot scales them):

=====================  ================  ==========
stored unit            shown as          factor
=====================  ================  ==========
m (TE, displacement)   µm                1e6
m/s²                   m/s²              1
rpm                    rpm               1
N/m (mesh stiffness)   N/(mm·µm)         1e-9
N (force)              kN                1e-3
s                      s                 1
=====================  ================  ==========
"""
from __future__ import annotations

import contextlib
from pathlib import Path

import numpy as np

#: stored SI unit -> (factor, shown unit)
DISPLAY_UNITS = {
    "m": (1e6, "µm"),
    "m/s²": (1.0, "m/s²"), "m/s^2": (1.0, "m/s²"), "m_s2": (1.0, "m/s²"),
    "rpm": (1.0, "rpm"),
    "N/m": (1e-9, "N/(mm·µm)"),
    "N": (1e-3, "kN"),
    "rad": (1.0, "rad"), "rad/s²": (1.0, "rad/s²"), "rad_s2": (1.0, "rad/s²"),
    "s": (1.0, "s"), "Hz": (1.0, "Hz"),
}

#: suffix of a derived.parquet column -> its SI unit (longest suffix first)
COLUMN_SUFFIXES = (("_m_s2", "m/s²"), ("_rad_s2", "rad/s²"), ("_rpm", "rpm"), ("_rad", "rad"), ("_m", "m"),
                   ("_n_m", "N/m"), ("_hz", "Hz"))

#: readable names of the derived signals
QUANTITY_NAMES = {
    "te_m": "TE", "loa_acceleration_m_s2": "LOA acceleration", "axial_displacement_m": "axial displacement",
    "axial_short_m": "axial displacement (short wave)", "axial_acceleration_m_s2": "axial acceleration",
    "pinion_speed_rpm": "pinion speed", "gear_speed_rpm": "gear speed", "mesh_cycle": "mesh cycle",
}


def column_unit(name: str) -> str:
    """SI unit of a derived.parquet column from its name's suffix ("" when it has none)."""
    for suf, unit in COLUMN_SUFFIXES:
        if name.endswith(suf):
            return unit
    return ""


def display_unit(unit: str) -> tuple[float, str]:
    """(factor, shown unit) of a quantity stored in ``unit``: a stored value times the factor is
    what the plot shows. Units without a rule are shown as stored."""
    return DISPLAY_UNITS.get(unit, (1.0, unit))


def quantity_name(name: str) -> str:
    """Readable name of a signal (the column name without its unit suffix when there is none)."""
    if name in QUANTITY_NAMES:
        return QUANTITY_NAMES[name]
    for suf, _ in COLUMN_SUFFIXES:
        if name.endswith(suf) and len(name) > len(suf):
            return name[: -len(suf)]
    return name


#: unit suffix of a parameter name as typed (``sim map --vary``, ``sim optimise --vary``) -> shown
#: unit. The prefix is the one the name carries (µm for relief amounts, mm for lengths): the
#: axis shows the values as typed.
PARAMETER_SUFFIXES = (("_um", "µm"), ("_mm", "mm"), ("_deg", "°"), ("_Nm", "N·m"), ("_rpm", "rpm"),
                      ("_ratio", "–"))
#: parameter names whose readable form is not the name without its suffix
PARAMETER_NAMES = {"torque_Nm": "pinion torque", "profile_shift": "profile shift coefficient",
                   "coupling_length_mm": "LTCA face coupling λ", "bias_amount_ratio": "bias amount / mean LSTE",
                   "bias_length_ratio": "bias length / half plane-of-action extent"}


def parameter_label(name: str) -> str:
    """Axis label of a design parameter as typed, with its unit: ``tip_relief_um.pinion`` ->
    ``"tip relief, pinion (µm)"``, ``torque_Nm`` -> ``"pinion torque (N·m)"``; a dimensionless
    one (``profile_shift``) -> ``"... (–)"``."""
    base, _, member = name.partition(".")
    unit = "–"
    readable = PARAMETER_NAMES.get(base)
    for suf, u in PARAMETER_SUFFIXES:
        if base.endswith(suf):
            unit = u
            readable = readable or base[: -len(suf)].replace("_", " ")
            break
    readable = readable or base.replace("_", " ")
    return label(f"{readable}, {member}" if member else readable, unit)


def label(quantity: str, unit: str) -> str:
    """Axis label ``"quantity (unit)"``; the unit is the *shown* one (see :func:`display_unit`)."""
    return f"{quantity} ({unit})" if unit else quantity


def pyplot():
    """matplotlib.pyplot, on the Agg backend (file output; no display needed) unless
    :func:`use_interactive` chose a window backend."""
    import sys

    if "matplotlib.pyplot" not in sys.modules:
        import matplotlib

        matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


#: interactive matplotlib backends tried, in order, when a window may be opened
INTERACTIVE_BACKENDS = ("QtAgg", "GTK4Agg", "GTK3Agg", "TkAgg", "MacOSX", "WXAgg")


def display_available() -> bool:
    """Whether a window can be shown: a desktop session (X11/Wayland) on Linux and the BSDs;
    macOS and Windows always have one unless running over SSH."""
    import os
    import sys

    if sys.platform in ("darwin", "win32"):
        return not os.environ.get("SSH_CONNECTION")
    return bool(os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY"))


def use_interactive() -> bool:
    """Switch pyplot to the first interactive backend that loads; False when none does (then the
    caller writes a PNG instead)."""
    plt = pyplot()
    for b in INTERACTIVE_BACKENDS:
        try:
            plt.switch_backend(b)
            return True
        except Exception:  # noqa: BLE001 - a backend whose toolkit is missing raises ImportError or its own
            continue
    plt.switch_backend("Agg")
    return False


#: rcParams of every rigpipe figure
STYLE = {
    "figure.dpi": 100, "savefig.dpi": 120, "font.size": 9, "axes.titlesize": 10, "axes.labelsize": 9,
    "axes.grid": True, "grid.alpha": 0.35, "grid.linewidth": 0.6, "lines.linewidth": 1.0,
    "axes.spines.top": False, "axes.spines.right": False, "legend.fontsize": 8, "legend.frameon": False,
}


@contextlib.contextmanager
def style():
    """The rigpipe figure style for the figures made inside the block."""
    plt = pyplot()
    with plt.rc_context(STYLE):
        yield plt


def subplots(nrows: int = 1, ncols: int = 1, *, width: float = 8.0, row_height: float = 2.4, **kw):
    """A figure in the rigpipe style (call inside :func:`style`)."""
    plt = pyplot()
    return plt.subplots(nrows, ncols, figsize=(width, row_height * nrows + 0.6), squeeze=False, **kw)


def save(fig, path: str | Path) -> Path:
    """Write ``fig`` as a PNG at ``path`` atomically (temporary name + rename: never a half-written
    image) and close it."""
    from rigpipe.fsutil import atomic_path, output_errors

    path = Path(path)
    plt = pyplot()
    try:
        with output_errors(path), atomic_path(path) as tmp:
            fig.savefig(tmp, format="png")
    finally:
        plt.close(fig)
    return path


def envelope(t: np.ndarray, y: np.ndarray, n_buckets: int) -> tuple[np.ndarray, np.ndarray]:
    """Min–max decimation for display: per bucket of consecutive samples, its minimum and its
    maximum, in time order. Every extreme survives (unlike averaging or striding), so the
    plotted envelope is the signal's; shorter inputs are returned unchanged."""
    n = y.size
    if n <= 2 * n_buckets:
        return t, y
    k = n // n_buckets
    m = k * n_buckets
    yb = y[:m].reshape(n_buckets, k)
    tb = t[:m].reshape(n_buckets, k)
    rows = np.arange(n_buckets)
    i_min = np.nanargmin(np.where(np.isfinite(yb), yb, np.inf), axis=1)
    i_max = np.nanargmax(np.where(np.isfinite(yb), yb, -np.inf), axis=1)
    first = np.minimum(i_min, i_max)
    second = np.maximum(i_min, i_max)
    idx = np.stack([first, second], axis=1)                       # in time order within a bucket
    tx = tb[rows[:, None], idx].ravel()
    yx = yb[rows[:, None], idx].ravel()
    return np.concatenate([tx, t[m:]]), np.concatenate([yx, y[m:]])
