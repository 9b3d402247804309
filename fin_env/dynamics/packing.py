"""The plant's flat parameter vector: layout and packing.

The hot loop reads every vehicle number from one contiguous float64 vector ``params`` at fixed offsets, so it needs
no objects, dicts or attribute look-ups per substep and compiles and batches unchanged. The offsets are module
constants (numba folds them as compile-time constants). ``pack_params`` is called once per vehicle (and again only
when a degradation changes a physical number at reset).

State layout (``STATE_DIM`` = 13): ``[x, y, z, q0, q1, q2, q3, u, v, w, p, q, r]``: NED position of the CG (m), the
body-to-NED attitude quaternion (scalar first), and ν in body axes. A quaternion keeps θ = ±90° regular.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from fin_env.config import VehicleConfig

__all__ = [
    "STATE_DIM",
    "PlantModifiers",
    "pack_params",
]

STATE_DIM = 13
I_POS, I_QUAT, I_NU = 0, 3, 7

# params offsets
P_MINV = 0  # 36: (M_RB + M_A)^-1, row-major
P_MRB = 36  # 36: M_RB, row-major
P_MA = 72  # 36: M_A, row-major
P_DLIN = 108  # 6: linear damping derivatives (≤ 0), drag scale applied
P_DQUAD = 114  # 6: quadratic damping derivatives (≤ 0), drag scale applied
P_MUNK = 120  # Munk-moment scale k_munk
P_W = 121  # weight (N)
P_B = 122  # buoyancy (N)
P_RG = 123  # 3: CG in body axes (m), zero with the origin at the CG
P_RB = 126  # 3: CB in body axes (m)
P_RHO = 129  # water density
P_SV = 130  # vertical tail area
P_RV = 131  # 3: vertical tail position
P_SH = 134  # horizontal tail area
P_RH = 135  # 3: horizontal tail position
P_CLA = 138  # tail lift slope (1/rad)
P_CDC = 139  # tail cross-flow drag coefficient
P_CURRENT = 140  # 3: water current velocity in NED (m/s)
P_CYCLE = 143  # fin cycle duration (s)
P_GRAVITY = 144  # g (m/s²)
P_NFIN = 145  # number of fins
P_FINPOS = 146  # 3 per fin: fin force application point (m)


@dataclass(frozen=True)
class PlantModifiers:
    """Physical changes applied when packing (the hooks that degradation and randomisation drive).

    Attributes:
        drag_scale: multiplies every hull damping derivative (the experiment's Styrofoam and wiring: about 1.85).
        mass_scale: multiplies the rigid-body mass and inertia (a mass error); buoyancy is unchanged.
        buoyancy_offset_n: added to the buoyancy B (N); positive floats up.
        current_ned_mps: constant water current in NED (m/s).
    """

    drag_scale: float = 1.0
    mass_scale: float = 1.0
    buoyancy_offset_n: float = 0.0
    current_ned_mps: tuple[float, float, float] = (0.0, 0.0, 0.0)


def skew(a: np.ndarray) -> np.ndarray:
    """The cross-product matrix S(a), S(a) b = a × b."""
    return np.array([[0.0, -a[2], a[1]], [a[2], 0.0, -a[0]], [-a[1], a[0], 0.0]])


def rigid_body_mass(mass: float, inertia: np.ndarray, r_g: np.ndarray) -> np.ndarray:
    """Fossen's M_RB for a body whose CG sits at ``r_g`` from the origin, with principal inertia about the CG."""
    m_rb = np.zeros((6, 6))
    s = skew(r_g)
    m_rb[:3, :3] = mass * np.eye(3)
    m_rb[:3, 3:] = -mass * s
    m_rb[3:, :3] = mass * s
    m_rb[3:, 3:] = np.diag(inertia) - mass * s @ s
    return m_rb


def param_size(n_fins: int) -> int:
    """Length of the packed vector for ``n_fins`` fins."""
    return P_FINPOS + 3 * n_fins


def pack_params(vehicle: VehicleConfig, modifiers: PlantModifiers | None = None) -> np.ndarray:
    """Pack a vehicle (and optional physical modifiers) into the flat parameter vector of the hot loop."""
    mod = modifiers or PlantModifiers()
    hull, tails, fins = vehicle.hull, vehicle.tails, vehicle.fin_model.fins
    r_g = np.zeros(3)
    m_rb = rigid_body_mass(hull.mass_kg * mod.mass_scale, np.asarray(hull.inertia_kg_m2) * mod.mass_scale, r_g)
    m_a = -np.diag(vehicle.added_mass.as_array())
    params = np.zeros(param_size(len(fins)))
    params[P_MINV : P_MINV + 36] = np.linalg.inv(m_rb + m_a).ravel()
    params[P_MRB : P_MRB + 36] = m_rb.ravel()
    params[P_MA : P_MA + 36] = m_a.ravel()
    params[P_DLIN : P_DLIN + 6] = vehicle.damping.linear() * mod.drag_scale
    params[P_DQUAD : P_DQUAD + 6] = vehicle.damping.quadratic() * mod.drag_scale
    params[P_MUNK] = vehicle.munk_scale
    params[P_W] = vehicle.weight_n * mod.mass_scale
    params[P_B] = vehicle.buoyancy_n + mod.buoyancy_offset_n
    params[P_RG : P_RG + 3] = r_g
    params[P_RB : P_RB + 3] = hull.r_b_m
    params[P_RHO] = vehicle.water.density_kg_m3
    params[P_SV] = tails.vertical.area_m2
    params[P_RV : P_RV + 3] = tails.vertical.position_m
    params[P_SH] = tails.horizontal.area_m2
    params[P_RH : P_RH + 3] = tails.horizontal.position_m
    params[P_CLA] = tails.lift_slope_per_rad
    params[P_CDC] = tails.crossflow_drag_coefficient
    params[P_CURRENT : P_CURRENT + 3] = mod.current_ned_mps
    params[P_CYCLE] = vehicle.fin_model.cycle_s
    params[P_GRAVITY] = vehicle.water.gravity_m_s2
    params[P_NFIN] = len(fins)
    for i, fin in enumerate(fins):
        params[P_FINPOS + 3 * i : P_FINPOS + 3 * i + 3] = fin.position_m
    return params
