"""What each rig sensor would record of a simulation (like with like).

A simulation knows every degree of freedom; a rig sensor sees one projection of
them. Comparing the model's ``loa_acc`` output directly with a measured LOA
acceleration that went through an edge-timing chain, a low-pass filter and a
numerical double derivative would compare unlike things. So the simulation is
first turned into what the sensors see, and those signals then go through the
recording's own processing chain (:func:`rigpipe.compare.run.compare_one`).

- **Encoders** see only their shaft's rotation: the absolute angles ``θp(t)``,
  ``θg(t)`` (nominal rotation included). The chain forms from them the
  transmission error ``Rbp·θp − Rbg·θg`` and its second derivative
  ``Δẍ = φ̈p·Rbp − φ̈g·Rbg`` (seed 003, "Experimental
  Setup and Validation"), exactly as for the measurement.
- **Accelerometers** see the translation of their mounting point along their
  axis: ``a = d · (ẍ, ÿ, z̈)`` of the body they sit on (the bearing of their
  shaft). In the lumped models a body is rigid and its bearing translates with
  its centre, so the mounting location does not change the signal; the FE models
  give node motions, which are used when a location-specific output exists.
- **The displacement probe** sees the axial motion ``d · (x, y, z)`` of its shaft
  (the pinion's ``z_p`` for an axial probe, seed 004).

Coordinates and named directions: :mod:`rigpipe.sensing` (seed 003 axes: ``y`` along
the line of action, ``z`` axial), which holds the projections shared with the virtual rig.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from rigpipe.sensing import _SUFFIX, AXES, body_motion, direction_vector, sensor_motion  # noqa: F401  (re-exported)


@dataclass
class VirtualChannel:
    """A simulated sensor signal, SI, on the simulation's time base (or resampled).

    Attributes
    ----------
    name : the rig sensor name
    kind : ``encoder`` (value = absolute angle, rad), ``accelerometer`` (m/s²),
        ``displacement`` (m)
    shaft : ``pinion`` / ``gear``
    t : (n,) s
    value : (n,)
    unit : SI unit
    formula : what was taken from the simulation, for the report
    """

    name: str
    kind: str
    shaft: str | None
    t: np.ndarray
    value: np.ndarray
    unit: str
    formula: str = ""


@dataclass
class SensorModels:
    """Virtual channels of all comparable sensors, and what could not be modelled (and why)."""

    channels: dict[str, VirtualChannel] = field(default_factory=dict)
    not_modelled: list[tuple[str, str]] = field(default_factory=list)


def sensor_models(sim, rig, *, alpha_wt: float | None = None, sensors=None) -> SensorModels:
    """Virtual channels for every sensor of ``rig`` that a simulation can be compared on.

    Parameters
    ----------
    sim : rigpipe.dynamics.outputs.SimResult (or an object with the same attributes)
    rig : rigpipe.rig.Rig
    alpha_wt : working transverse pressure angle (rad), for tangential/radial directions
    sensors : iterable of sensor names to model (default: all of the rig's
        encoders, accelerometers and displacement probes)

    Returns
    -------
    SensorModels. Torque and speed sensors set the operating point and are not
    compared; sensors the model cannot produce are listed in ``not_modelled``.
    """
    out = SensorModels()
    t = np.asarray(sim.t, dtype=float)
    if alpha_wt is None and any(s.direction in ("tangential", "radial") for s in rig.sensors):
        from rigpipe.gears.geometry import PairGeometry

        alpha_wt = PairGeometry.from_spec(rig.gear_pair).alpha_wt
    chosen = rig.sensors if sensors is None else [rig.sensor(n) for n in sensors]
    for s in chosen:
        if s.kind == "encoder":
            if s.shaft not in ("pinion", "gear"):
                out.not_modelled.append((s.name, "encoder without a shaft"))
                continue
            th = np.asarray(sim.theta_p if s.shaft == "pinion" else sim.theta_g, dtype=float)
            out.channels[s.name] = VirtualChannel(s.name, "encoder", s.shaft, t, th, "rad",
                                                  f"θ{_SUFFIX[s.shaft]} (absolute angle)")
        elif s.kind in ("accelerometer", "displacement"):
            try:   # the projection the virtual rig uses too (rigpipe.sensing)
                v, formula = sensor_motion(sim, s, alpha_wt)
            except LookupError as exc:
                out.not_modelled.append((s.name, str(exc)))
                continue
            shaft = s.shaft or "pinion"
            out.channels[s.name] = VirtualChannel(s.name, s.kind, shaft, t, v,
                                                  "m/s^2" if s.kind == "accelerometer" else "m", formula)
    return out


def resample(t: np.ndarray, x: np.ndarray, t_new: np.ndarray, *, angle_speed: float | None = None) -> np.ndarray:
    """Cubic-spline resampling of a simulated signal onto the chain's time grid.

    For an absolute angle pass ``angle_speed`` (rad/s): the nominal rotation Ω·t is
    taken out before interpolating and put back after, so only the small vibratory
    part is interpolated. A C² cubic spline keeps the second derivative continuous
    (PCHIP would not); its error for a sinusoid of angular frequency ω at step h is at
    most (5/384)·(ωh)⁴ of the amplitude (C. A. Hall, "On error bounds for spline
    interpolation", J. Approx. Theory 1 (1968) 209-218), under 1.3·10⁻⁴ when the
    simulation has at least 20 samples per period of the highest frequency the chain
    keeps. See :func:`resample_many`.
    """
    return resample_many(t, {"x": (x, angle_speed)}, t_new)["x"]


def resample_many(t: np.ndarray, columns: dict[str, tuple[np.ndarray, float | None]],
                  t_new: np.ndarray) -> dict[str, np.ndarray]:
    """:func:`resample` of several signals at once.

    ``columns`` maps name -> (values, angle_speed or None). On a uniform simulation
    grid the interpolating cubic spline is evaluated as a cubic B-spline
    (``scipy.ndimage.map_coordinates``, order 3 with its prefilter; M. Unser, "Splines:
    a perfect fit for signal and image processing", IEEE SPM 16 (1999)), which equals
    the not-a-knot :class:`scipy.interpolate.CubicSpline` away from the ends (mirror
    boundary: the two differ only over the first and last ~10 samples, far inside the
    part the chain trims) and is 2-3x faster; a non-uniform grid uses CubicSpline.
    """
    from scipy import ndimage
    from scipy.interpolate import CubicSpline

    if not columns:
        return {}
    t = np.asarray(t, dtype=float)
    t_new = np.asarray(t_new, dtype=float)
    if t_new.size and (t_new[0] < t[0] - 1e-12 or t_new[-1] > t[-1] + 1e-12):
        raise ValueError("resample: the new grid extends beyond the simulated record")
    dt = (t[-1] - t[0]) / (t.size - 1)
    uniform = t.size > 3 and np.allclose(np.diff(t), dt, rtol=1e-6, atol=0.0)
    out: dict[str, np.ndarray] = {}
    pos = ((t_new - t[0]) / dt)[None, :]
    for k, (x, w) in columns.items():
        y = np.asarray(x, dtype=float) - (0.0 if w is None else w * t)
        if uniform:
            v = ndimage.map_coordinates(y, pos, order=3, mode="mirror")
        else:
            v = CubicSpline(t, y)(t_new)
        out[k] = v + (0.0 if w is None else w * t_new)
    return out
