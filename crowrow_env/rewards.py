"""The learning reward, term by term (each term is reported in ``info["reward_terms"]``).

Per control step of length h (s), with W the feature image width, omega_max the
action bound and c0 = row_spacing / 2 (the corridor half-width):

    progress     = +k_progress * (delta s) / (v_d h) * h    distance gained along the row
    image        = -k_image * ((e_x / (W/2))^2 + e_theta^2) * h   (measured; 1 if no line)
    cross_track  = -k_cross_track * (ct / c0)^2 * h
    heading      = -k_heading * heading_error^2 * h
    effort       = -k_effort * (omega / omega_max)^2 * h
    smoothness   = -k_smoothness * (delta omega / omega_max)^2 / h * 0.01
    damage       = -k_damage * (new plants damaged this step)
    termination  = -k_termination on leaving the corridor or tipping over

With the defaults, a robot that follows the row perfectly at v_d earns about +1 per
second; every penalty is dimensionless and scaled so that its typical size during poor
tracking is comparable.
"""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class RewardWeights:
    """Weights of the reward terms (see the module docstring)."""

    progress: float = 1.0
    image: float = 0.5
    cross_track: float = 1.0
    heading: float = 0.5
    effort: float = 0.05
    smoothness: float = 0.05
    damage: float = 0.1
    termination: float = 10.0


def reward_terms(
    w: RewardWeights, *, h: float, v_d: float, ds: float, e_x_norm: float, e_theta: float,
    ct_norm: float, heading_error: float, omega_norm: float, d_omega_norm: float,
    new_damage: int, failed: bool,
) -> dict[str, float]:
    """The reward terms of one step; the reward is their sum."""
    return {
        "progress": w.progress * ds / v_d,
        "image": -w.image * (e_x_norm * e_x_norm + e_theta * e_theta) * h,
        "cross_track": -w.cross_track * ct_norm * ct_norm * h,
        "heading": -w.heading * heading_error * heading_error * h,
        "effort": -w.effort * omega_norm * omega_norm * h,
        "smoothness": -w.smoothness * d_omega_norm * d_omega_norm * 0.01 / h,
        "damage": -w.damage * new_damage,
        "termination": -w.termination if failed else 0.0,
    }
