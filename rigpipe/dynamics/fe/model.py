"""The ``fe_seed000`` model type: seed 000's finite-element system from a
model card plus a layout file, solved by the Fourier-series method into a
:class:`rigpipe.dynamics.outputs.SimResult`.

Card (``sims/*.toml``, format of :mod:`rigpipe.dynamics.cards`; SI after
conversion)::

    [model] type = "fe_seed000"
    params.fe.layout                  layout file, relative to the card (text)
    params.drive.rotation             "anticlockwise" | "clockwise" (pinion, seed 000 "±/∓" of V)
    params.drive.helix_hand           "right" | "left" (pinion)
    params.mesh.installation_phase    ψ, rad (from ``installation_phase_deg``)
    params.mesh.excitation, mesh.stiffness_method, mesh.n_positions,
    mesh.n_slices, mesh.coupling_length_mm   (as the lumped cards; LTCA: rigpipe.gears.ltca_config)
    params.mesh.damping_ratio         ζ of c_m = 2ζ√(k̄ m_e)
    params.damping.rayleigh_alpha0    α0, 1/s (key ``rayleigh_alpha0_Hz``), seed 000 eq. (15)
    params.damping.rayleigh_alpha1    α1, s
    params.output.period_count        mesh periods in the returned record

Layout file (lists are allowed there; engineering units as the keys say):

- ``[[shaft]]`` — ``name``, ``node_z_mm``, ``outer_diameter_mm`` (one per
  element, or one value), optional ``inner_diameter_mm``, ``youngs_modulus_Pa``,
  ``density_kg_m3``, ``poisson_ratio``, ``source``;
- ``[[gear]]`` — ``name`` ("pinion" or "wheel"), ``shaft``, ``node`` (or ``z_mm``, which
  must be a node of the shaft), optional
  ``bore_mm`` (rigid disk from the working pitch diameter and face width) or
  ``mass_kg`` + ``polar_inertia_kgm2`` + ``diametral_inertia_kgm2``;
- ``[[bearing]]`` — ``name``, ``shaft``, ``node``, ``stiffness`` (6 values:
  N/m ×3, N·m/rad ×3), ``damping`` (6 values, N·s/m, N·m·s/rad);
- ``[power]`` — ``input_shaft``, ``input_node``: where the pinion torque enters.
  The load is a ``[[bearing]]`` with a θz (brake coupling) stiffness.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from rigpipe.errors import InputError
from rigpipe.fsutil import read_toml

from .assembly import FESystem, NodeRef, Shaft, assemble
from .bearing import Bearing
from .disk import RigidDisk
from .fourier import fourier_response
from .mesh_element import projection_vector


def _req(t: dict, key: str, where: str):
    if key not in t:
        raise InputError(f"{where}.{key}: missing")
    return t[key]


_LAYOUT_KEYS = {
    "": {"shaft", "gear", "bearing", "power"},
    "shaft": {"name", "node_z_mm", "outer_diameter_mm", "inner_diameter_mm", "youngs_modulus_Pa",
              "density_kg_m3", "poisson_ratio", "source"},
    "gear": {"name", "shaft", "node", "z_mm", "bore_mm", "mass_kg", "polar_inertia_kgm2",
             "diametral_inertia_kgm2", "source"},
    "bearing": {"name", "shaft", "node", "stiffness", "damping", "source"},
    "power": {"input_shaft", "input_node", "source"},
}
#: card parameters the fe_seed000 type reads (SI keys of Card.params)
FE_PARAMS = {"fe.layout", "drive.rotation", "drive.helix_hand", "mesh.installation_phase", "mesh.excitation",
             "mesh.stiffness_method", "mesh.n_positions", "mesh.n_slices", "mesh.coupling_length", "mesh.hertz", "mesh.damping_ratio", "mesh.pitch_error_mean",
             "mesh.pitch_error_amplitude", "mesh.pitch_error_phase", "damping.rayleigh_alpha0",
             "damping.rayleigh_alpha1", "output.period_count"}


def check_layout_keys(layout: dict, where: str) -> None:
    """Refuse unknown keys in a layout file (a typo would otherwise be silently ignored)."""
    bad = sorted(set(layout) - _LAYOUT_KEYS[""])
    if bad:
        raise InputError(f"{where}: unknown table(s) {', '.join(bad)} (known: {', '.join(sorted(_LAYOUT_KEYS['']))})")
    for kind in ("shaft", "gear", "bearing"):
        tabs = layout.get(kind, [])
        if not isinstance(tabs, list):
            raise InputError(f"{where}: {kind}: must be an array of tables ([[{kind}]])")
        for i, t in enumerate(tabs):
            bad = sorted(set(t) - _LAYOUT_KEYS[kind])
            if bad:
                raise InputError(f"{where}: {kind}[{i}]: unknown key(s) {', '.join(bad)} "
                                 f"(known: {', '.join(sorted(_LAYOUT_KEYS[kind]))})")
    bad = sorted(set(layout.get("power", {})) - _LAYOUT_KEYS["power"])
    if bad:
        raise InputError(f"{where}: power: unknown key(s) {', '.join(bad)}")


def _floats(v, n: int | None, where: str) -> np.ndarray:
    a = np.atleast_1d(np.asarray(v, float))
    if n is not None:
        if a.size == 1:
            a = np.full(n, a[0])
        if a.size != n:
            raise InputError(f"{where}: expected {n} values, got {a.size}")
    if not np.all(np.isfinite(a)):
        raise InputError(f"{where}: values must be finite")
    return a


def _node_at(shafts: list[Shaft], name: str, z: float, where: str) -> int:
    """Index of the node of shaft ``name`` at axial position ``z`` (m, within 1 µm)."""
    for sh in shafts:
        if sh.name == name:
            zz = np.asarray(sh.node_z)
            if not zz[0] - 1e-6 <= z <= zz[-1] + 1e-6:
                raise InputError(f"{where}: z = {z * 1e3:g} mm is off shaft '{name}' "
                                 f"(it spans {zz[0] * 1e3:g}..{zz[-1] * 1e3:g} mm)")
            i = int(np.argmin(np.abs(zz - z)))
            if abs(zz[i] - z) > 1e-6:
                raise InputError(f"{where}: z = {z * 1e3:g} mm is not a node of shaft '{name}' "
                                 f"(nearest node {i} at {zz[i] * 1e3:g} mm); add a node there")
            return i
    raise InputError(f"{where}: shaft '{name}' does not exist (shafts: {sorted(s.name for s in shafts)})")


class ContactLossWarning(UserWarning):
    """The dynamic mesh deflection went negative: the teeth separate and the linear,
    always-in-contact FE solution (Fourier series or Newmark on K(t)) is not valid."""


def build_fe_system(spec, pinion_torque_Nm: float, params: dict, layout: dict, exc,
                    where: str = "card") -> tuple[FESystem, dict]:
    """Assemble the seed 000 FE system (see module doc).

    Parameters
    ----------
    spec : GearPairSpec
    pinion_torque_Nm : pinion torque, N·m (> 0)
    params : the card's SI parameters (``Card.params``)
    layout : the parsed layout file
    exc : MeshExcitation (transverse k(t), e(t) over one mesh period)
    where : prefix of error messages (the layout file)

    Returns
    -------
    tuple
        ``(system, info)`` with ``info`` holding the geometry, torque, teeth
        and the rotation sign used by :func:`fe_result`.
    """
    from rigpipe.dynamics.mesh import equivalent_mass, mesh_damping, mesh_geometry

    geo = mesh_geometry(spec)
    w = where
    torque = float(pinion_torque_Nm)
    rot_s = params.get("drive.rotation", "anticlockwise")
    if rot_s not in ("anticlockwise", "clockwise"):
        raise InputError(f"{w}: params.drive.rotation: {rot_s!r} must be 'anticlockwise' or 'clockwise'")
    s = 1 if rot_s == "anticlockwise" else -1
    hand = params.get("drive.helix_hand", "right")
    if hand not in ("right", "left"):
        raise InputError(f"{w}: params.drive.helix_hand: {hand!r} must be 'right' or 'left'")
    h = (1 if hand == "right" else -1) * s

    shafts = []
    for i, t in enumerate(_req(layout, "shaft", w)):
        ws = f"{w}: shaft[{i}]"
        z = _floats(_req(t, "node_z_mm", ws), None, f"{ws}.node_z_mm") * 1e-3
        do = _floats(_req(t, "outer_diameter_mm", ws), z.size - 1, f"{ws}.outer_diameter_mm") * 1e-3
        di = _floats(t.get("inner_diameter_mm", 0.0), z.size - 1, f"{ws}.inner_diameter_mm") * 1e-3
        shafts.append(Shaft(str(_req(t, "name", ws)), z, do, di, float(t.get("youngs_modulus_Pa", spec.youngs_modulus)),
                            float(t.get("density_kg_m3", spec.density)), float(t.get("poisson_ratio", spec.poisson_ratio))))
    disks = {}
    for i, t in enumerate(_req(layout, "gear", w)):
        wg = f"{w}: gear[{i}]"
        name = str(_req(t, "name", wg))
        if name not in ("pinion", "wheel"):
            raise InputError(f"{wg}.name: {name!r} must be 'pinion' or 'wheel'")
        shaft = str(_req(t, "shaft", wg))
        if "z_mm" in t and "node" not in t:
            ref = NodeRef(shaft, _node_at(shafts, shaft, float(t["z_mm"]) * 1e-3, f"{wg} '{name}'"))
        else:
            ref = NodeRef(shaft, int(_req(t, "node", wg)))
        if "mass_kg" in t:
            d = RigidDisk(float(t["mass_kg"]), float(_req(t, "polar_inertia_kgm2", wg)),
                          float(_req(t, "diametral_inertia_kgm2", wg)), wg)
        else:
            r = (geo.rb_p if name == "pinion" else geo.rb_g) / math.cos(geo.alpha_wt)
            d = RigidDisk.solid_cylinder(2 * r, spec.face_width, spec.density, float(t.get("bore_mm", 0.0)) * 1e-3, wg)
        disks[name] = (ref, d)
    if set(disks) != {"pinion", "wheel"}:
        raise InputError(f"{w}: gear: need one 'pinion' and one 'wheel', got {sorted(disks)}")
    bearings = {}
    for i, t in enumerate(_req(layout, "bearing", w)):
        wb = f"{w}: bearing[{i}]"
        name = str(_req(t, "name", wb))
        ref = NodeRef(str(_req(t, "shaft", wb)), int(_req(t, "node", wb)))
        k = tuple(_floats(_req(t, "stiffness", wb), 6, f"{wb}.stiffness"))
        c = tuple(_floats(t.get("damping", [0.0] * 6), 6, f"{wb}.damping"))
        bearings[name] = (ref, Bearing(k, c, f"{wb} '{name}'"))
    pw = _req(layout, "power", w)
    tin = NodeRef(str(_req(pw, "input_shaft", f"{w}: power")), int(_req(pw, "input_node", f"{w}: power")))

    V = projection_vector(geo.rb_p, geo.rb_g, geo.alpha_wt, geo.beta_b,
                          float(params.get("mesh.installation_phase", 0.0)), s, h)
    Ip, Ig = disks["pinion"][1].polar_inertia, disks["wheel"][1].polar_inertia
    zeta = float(params.get("mesh.damping_ratio", 0.07))
    c_m = mesh_damping(zeta, exc.k_mean, equivalent_mass(Ip, Ig, geo.rb_p, geo.rb_g))
    sysm = assemble(shafts, disks, bearings, (disks["pinion"][0], disks["wheel"][0]), V, exc.k_t, exc.e_t, c_m,
                    [(tin, s * torque)],
                    (float(params.get("damping.rayleigh_alpha0", 0.0)), float(params.get("damping.rayleigh_alpha1", 0.0))),
                    w)
    info = {"geometry": geo, "torque_Nm": torque, "rotation": s, "z_pinion": spec.teeth[0],
            "excitation": exc.source, "n_periods": int(params.get("output.period_count", 20)), "ltca": exc.ltca}
    return sysm, info


def fe_result(sysm: FESystem, info: dict, speed_rpm: float, card_name: str = "",
              n_periods: int | None = None, solver: str = "fourier"):
    """Solve and package as ``SimResult`` (rigpipe.dynamics.outputs): DTE, normal
    mesh force, LOA acceleration, gear node DOFs and accelerations, dynamic
    bearing forces (seed 000 eqs. (36)–(37)).

    ``solver="fourier"`` (default): seed 000's Fourier-series method, the periodic
    solution tiled over ``n_periods`` mesh periods; ``"newmark"``: Newmark-β on the
    full time-variant system (60 periods from the static state, the last
    ``n_periods`` kept), the step halved until the RMS DTE changes by less than
    0.2 % (:func:`.timedomain.newmark_converged`) — the reference, ~100× slower.

    Both solve a linear mesh that never separates; where the dynamic mesh deflection
    ``DTE − e`` goes negative (contact loss) a :class:`ContactLossWarning` is issued,
    ``meta["contact_loss"]`` is True and ``meta["steady_check"]`` says so.
    """
    from rigpipe.dynamics.outputs import SimResult

    speed = float(speed_rpm)
    if not speed > 0:
        raise InputError(f"{card_name or 'card'}: pinion speed must be > 0 rpm for a dynamic run, got {speed}")
    if solver not in ("fourier", "newmark"):
        raise InputError(f"{card_name or 'card'}: solver {solver!r}: model type fe_seed000 has 'fourier' and 'newmark'")
    geo = info["geometry"]
    s = info["rotation"]
    n_per = info["n_periods"] if n_periods is None else int(n_periods)
    fr = fourier_response(sysm, speed, info["z_pinion"])
    n = fr.t.size
    if solver == "fourier":
        reps = lambda a: np.tile(a, (n_per,) + (1,) * (a.ndim - 1))  # noqa: E731  periodic steady state
        x, a, v = reps(fr.x), reps(fr.a), reps(fr.v)
        label = "fourier-series (seed 000 eq. (35))"
        transient = 0.0
        steady, check = True, "periodic solution by construction (Fourier series, seed 000 eq. (35))"
    else:
        from .timedomain import newmark_converged

        n_tot = max(60, n_per + 40)
        _, x, v, a, seq = newmark_converged(sysm, speed, info["z_pinion"], n_periods=n_tot, keep_periods=n_per,
                                            start_steps=n)
        r = seq[-1][0] // n                        # steps per period = n · 2^j: back to the table's grid
        x, v, a = x[::r], v[::r], a[::r]
        label = f"newmark-beta (full time-variant system, {seq[-1][0]} steps per mesh period)"
        transient = (n_tot - n_per) / fr.mesh_frequency
        steady, check = None, (f"not checked: {n_tot - n_per} mesh periods from the static state discarded; "
                               f"step converged: RMS DTE " + " → ".join(f"{q * 1e6:.4g}" for _, q in seq)
                               + f" µm with {seq[0][0]}…{seq[-1][0]} steps per period")
    t = np.arange(n * n_per) / (n * fr.mesh_frequency)
    ip, ig = 6 * sysm.mesh.pinion_node, 6 * sysm.mesh.gear_node
    om_p = 2 * np.pi * speed / 60.0
    om_g = om_p * geo.teeth[0] / geo.teeth[1]
    phi_p, phi_g = s * x[:, ip + 5], -s * x[:, ig + 5]
    dte = x @ sysm.Vg
    k, e = sysm.mesh.sample(t * fr.mesh_frequency)
    defl_min = float(np.min(dte - e))
    if defl_min < 0:
        import warnings

        msg = (f"{card_name or 'fe_seed000'}: contact loss at {speed:g} rpm (dynamic mesh deflection down to "
               f"{defl_min * 1e6:.3g} µm): the {solver} solution assumes a linear mesh always in contact "
               f"and is not valid here")
        warnings.warn(msg, ContactLossWarning, stacklevel=2)
        check += "; CONTACT LOSS: linear always-in-contact assumption fails, result not valid"
    cb = math.cos(geo.beta_b)
    fmesh = np.maximum(k * (dte - e) + sysm.mesh.c * (v @ sysm.Vg), 0.0) / cb
    dof = {"theta_p": phi_p, "theta_g": phi_g}
    acc = {}
    # gear-node translations in the comparison frame of rigpipe.compare (seed 003 frame):
    # y along the transverse line of action n_t, z along the shaft, x = n_t × ẑ
    nt = sysm.mesh.V[:2] / np.linalg.norm(sysm.mesh.V[:2])   # V's pinion x, y part is n_t
    xt = np.array([nt[1], -nt[0]])
    for b, off in (("p", ip), ("g", ig)):
        for arr, out in ((x, dof), (a, acc)):
            out[f"y_{b}"] = arr[:, off] * nt[0] + arr[:, off + 1] * nt[1]
            out[f"x_{b}"] = arr[:, off] * xt[0] + arr[:, off + 1] * xt[1]
            out[f"z_{b}"] = arr[:, off + 2].copy()
    bf = {}
    for name, F in sysm.bearing_forces(x, v).items():
        b = sysm.bearings[name][1]
        for j, d in enumerate(("x", "y", "z")):
            if b.stiffness[j] or b.damping[j]:
                bf[f"{name}_{d}"] = F[:, j]
    meta = {"pinion_speed_rpm": speed, "pinion_torque_Nm": info["torque_Nm"],
            "mesh_frequency_Hz": fr.mesh_frequency, "card": card_name, "model_type": "fe_seed000",
            "dt_s": float(t[1] - t[0]), "transient_s": transient, "steady": steady, "steady_check": check,
            "solver": label,
            "vef_pp_N": float(np.ptp(fr.vef)), "contact_loss": defl_min < 0, "mesh_deflection_min_um": defl_min * 1e6, "excitation": info["excitation"], "ltca": info.get("ltca"),
            "n_dof": sysm.ndof,
            "rb_p_m": geo.rb_p, "rb_g_m": geo.rb_g, "teeth": list(geo.teeth),
            "gear_torque_Nm": info["torque_Nm"] * geo.rb_g / geo.rb_p}
    return SimResult(t, om_p * t + phi_p, om_g * t + phi_g, dte, fmesh,
                     a[:, ip + 5] * s * geo.rb_p + a[:, ig + 5] * s * geo.rb_g, dof, acc, bf, meta)


def load_layout(card_path: Path, rel: str) -> tuple[dict, str]:
    """Read the layout file named by ``params.fe.layout`` (relative to the card)."""
    p = (Path(card_path).parent / rel) if not Path(rel).is_absolute() else Path(rel)
    if not p.exists():
        raise InputError(f"{card_path}: params.fe.layout: {rel!r} — no such file ({p})")
    return read_toml(p), str(p)


@dataclass
class FEModel:
    """Prepared ``fe_seed000`` model (picklable): the assembled system for one
    gear pair and torque; :meth:`simulate` solves one speed."""

    card_name: str
    system: FESystem
    info: dict = field(default_factory=dict)

    @property
    def geometry(self):
        """Mesh geometry (rigpipe.dynamics.mesh.MeshGeometry)."""
        return self.info["geometry"]

    @property
    def pinion_torque_Nm(self) -> float:
        return float(self.info["torque_Nm"])

    def assembled(self) -> FESystem:
        """The assembled system (``.natural_frequencies()`` for sweeps)."""
        return self.system

    def simulate(self, pinion_speed_rpm: float, duration_s: float | None = None, *, solver: str | None = None,
                 record_periods: int | None = None, **opts):
        """Steady-state SimResult by the Fourier-series method (seed 000 eq. (35)),
        or ``solver="newmark"``; ``duration_s`` (or ``record_periods``) sets the
        record length in whole mesh periods."""
        if opts:
            raise InputError(f"{self.card_name}: option(s) {', '.join(sorted(opts))} not supported by fe_seed000")
        n_per = None if record_periods is None else max(1, int(record_periods))
        if duration_s is not None:
            fm = self.info["z_pinion"] * float(pinion_speed_rpm) / 60.0
            n_per = max(1, int(math.ceil(float(duration_s) * fm)))
        return fe_result(self.system, self.info, pinion_speed_rpm, self.card_name, n_per, solver or "fourier")


def _build(card, spec, pinion_torque_Nm: float) -> FEModel:
    from rigpipe.dynamics.lumped import excitation_for

    if spec is None:
        raise InputError(f"{card.path}: [gear_pair]: model type fe_seed000 needs a gear pair")
    if not pinion_torque_Nm > 0:
        raise InputError(f"{card.path}: pinion torque must be > 0 N·m, got {pinion_torque_Nm}")
    unknown = sorted(set(card.params) - FE_PARAMS)
    if unknown:
        raise InputError(f"{card.path}: params.{unknown[0]}: not a parameter of model type fe_seed000 "
                         f"({len(unknown)} unknown; known: {', '.join(sorted(FE_PARAMS))})")
    layout, lpath = load_layout(card.path, card.params["fe.layout"])
    check_layout_keys(layout, lpath)
    exc = excitation_for(card.params, spec, pinion_torque_Nm, str(card.path))
    sysm, info = build_fe_system(spec, pinion_torque_Nm, card.params, layout, exc, lpath)
    return FEModel(card.name, sysm, info)


def register() -> None:
    from rigpipe.dynamics.cards import register_model

    register_model("fe_seed000", _build, required=("fe.layout",))
