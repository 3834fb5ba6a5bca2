"""Metabolic power of MuJoCo muscles by Umberger et al.'s muscle energy model.

Umberger B. R., Gerritsen K. G. M., Martin P. E. (2003) A model of human muscle energy
expenditure, *Comput Methods Biomech Biomed Engin* 6:99-111: per kilogram of muscle, the
activation-maintenance heat (1.28 %FT + 25 W/kg, scaled by a^0.6), the shortening heat (by
fibre speed, slow and fast fibres apart, scaled by a^2) or lengthening heat (4 x the
slow-fibre coefficient, scaled by a), all times S = 1.5 for aerobic work, plus the fibres'
mechanical power (negative work included); the heat rate is at least 1 W/kg and a resting
1.2 W/kg per body kilogram is added for a gross cost (OpenSim's Umberger probe defaults). No
library computes it from MuJoCo's muscle state, hence this module.

MuJoCo's muscles have rigid tendons, so fibre speed is the actuator's length speed in units
of its optimal length L0 ((lengthrange span) / (operating range span)); muscle mass is
F_max / sigma * rho * L0 (specific tension 0.25 MPa, density 1059.7 kg/m^3, the probe's
defaults). The length-dependent scaling of the full model is left out.
"""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np

from biomimic.bodies.registry import muscle_ids


@dataclass(frozen=True)
class UmbergerParams:
    fast_twitch_pct: float = 50.0
    """Share of fast fibres; 50 % for every muscle unless a table says otherwise."""
    vmax_fast: float = 10.0  # optimal lengths per second
    vmax_slow: float = 4.0  # a fast fibre's / 2.5
    aerobic_scale: float = 1.5
    specific_tension_pa: float = 0.25e6
    density_kg_m3: float = 1059.7
    min_heat_w_kg: float = 1.0


def muscle_geometry(model: mujoco.MjModel) -> tuple[np.ndarray, np.ndarray]:
    """(optimal length L0 in m, mass in kg) of each muscle actuator."""
    ids = muscle_ids(model)
    span = model.actuator_gainprm[ids, 1] - model.actuator_gainprm[ids, 0]
    l0 = (model.actuator_lengthrange[ids, 1] - model.actuator_lengthrange[ids, 0]) / span
    fmax = model.actuator_gainprm[ids, 2]
    if np.any(fmax <= 0):
        raise ValueError("muscles with automatic force scaling (force < 0) need their compiled peak force")
    mass = fmax / UmbergerParams.specific_tension_pa * UmbergerParams.density_kg_m3 * l0
    return l0, mass


def metabolic_power(
    activation: np.ndarray,
    velocity: np.ndarray,
    force: np.ndarray,
    l0: np.ndarray,
    mass: np.ndarray,
    p: UmbergerParams = UmbergerParams(),  # noqa: B008 (frozen)
) -> np.ndarray:
    """(T, M) metabolic power of each muscle (W) from its activation (0-1), length speed
    (m/s, lengthening positive) and force (N, MuJoCo's sign: pulling is negative)."""
    a = np.clip(activation, 0.0, 1.0)
    v = np.asarray(velocity) / l0  # L0/s
    ft = p.fast_twitch_pct / 100.0
    h_am = 1.28 * p.fast_twitch_pct + 25.0
    alpha_slow, alpha_fast = 100.0 / p.vmax_slow, 153.0 / p.vmax_fast
    shortening = -(alpha_slow * v * (1.0 - ft) + alpha_fast * v * ft)
    lengthening = 4.0 * alpha_slow * v
    h_sl = np.where(v <= 0, shortening * a**2, lengthening * a)
    heat = np.maximum(p.aerobic_scale * (h_am * a**0.6 + h_sl), p.min_heat_w_kg)  # W/kg
    work = np.asarray(force) * np.asarray(velocity)  # W: tension times shortening speed
    return heat * mass + work


def cost_of_transport(power_w: np.ndarray, body_mass: float, speed_m_s: float, basal_w_kg: float = 1.2) -> dict:
    """Net (muscles only) and gross (plus a resting rate, 1.2 W/kg by default) cost of
    transport in J/kg/m from (T, M) muscle powers."""
    muscles = float(np.sum(power_w, axis=1).mean())
    net = muscles / (body_mass * max(speed_m_s, 1e-6))
    return {
        "muscle_power_w": muscles,
        "net_j_kg_m": net,
        "gross_j_kg_m": net + basal_w_kg / max(speed_m_s, 1e-6),
        "basal_w_kg": basal_w_kg,
    }
