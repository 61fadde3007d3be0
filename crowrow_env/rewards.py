"""The learning reward, term by term (each term is reported in ``info["reward_terms"]``).

The reward of one control step (h = 0.01 s) is the sum of the terms below. It is built
so that following the row is worth clearly more than failing, in discounted terms, at
any discount: a positive tracking term per step, in [0, 1], and a termination penalty on
the scale of a whole discounted return.

With ct the cross-track error (m), psi the heading error (rad), ds the arc length gained
along the row this step (m), v_d the desired speed (m/s), omega the applied yaw rate and
omega_cmd the commanded one (rad/s), omega_max the action bound (rad/s):

    tracking     = k_tracking * progress * g(ct)                       in [0, k_tracking]
        progress = clip(ds / (v_d h), 0, 1)       (1 at v_d straight along the row; this
                   also rewards a small heading error, cos psi)
        g(ct)    = (1 - b) exp(-(ct / c_near)^2) + b exp(-(ct / c_far)^2)        in [0, 1]
                   (c_near = 0.1 m: precise following; c_far = 0.5 m: a gradient while
                   reaching the row from the start, b = 0.5)
    heading      = -k_heading * psi^2                                   (psi in rad)
    effort       = -k_effort * (omega / omega_max)^2                     in [-k_effort, 0]
    smoothness   = -k_smoothness * ((omega_cmd - omega_cmd_prev) / omega_max)^2
                   (the change of the command between control steps; under an action
                   repeat of k steps it is non-zero only at decisions)
    damage       = -k_damage * (new plants damaged this step)
    termination  = -k_termination on leaving the corridor or tipping over (once)

Scale, with the defaults: a robot on the row at v_d earns about +1 per control step,
i.e. +100 per second, +6,000 in a 60 s episode; a decision of k = 3 repeated control
steps (the camera rate, 33 Hz) earns up to +3. With gamma = 0.99 per decision the
discounted value of following is about 3 / (1 - 0.99) = 300, and the termination
penalty (-100) costs about a third of it: a policy that leaves the row after 2.5 s
(83 decisions) has a discounted return near -0.99^83 * 100 = -43 plus the little it
tracked, against about +80 to +250 for one that reaches the row and follows it (the
first seconds of the ``paper`` start, 0.6 m beside the row, earn little). The penalties
are small per step next to the tracking term: they break ties towards smooth, gentle
control (the MAD of omega) without turning the return negative.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields

#: The names of the terms, in the order :func:`reward_terms` returns them.
TERMS = ("tracking", "heading", "effort", "smoothness", "damage", "termination")


@dataclass(frozen=True)
class RewardWeights:
    """Weights and widths of the reward terms (see the module docstring).

    Attributes:
        tracking: k_tracking, the per-step tracking reward at zero error (dimensionless).
        c_near, c_far: the widths (m) of the two cross-track Gaussians of g(ct).
        far_share: b, the share of the wide Gaussian in g (in [0, 1]).
        heading: k_heading, per rad^2 of heading error.
        effort: k_effort, per (omega / omega_max)^2.
        smoothness: k_smoothness, per ((delta omega_cmd) / omega_max)^2.
        damage: k_damage, per plant newly damaged.
        termination: k_termination, once, on leaving the corridor or tipping over.
    """

    tracking: float = 1.0
    c_near: float = 0.1
    c_far: float = 0.5
    far_share: float = 0.5
    heading: float = 0.2
    effort: float = 0.1
    smoothness: float = 2.0
    damage: float = 0.5
    termination: float = 100.0

    def __post_init__(self) -> None:
        for f in fields(self):
            value = getattr(self, f.name)
            if not (isinstance(value, (int, float)) and math.isfinite(value) and value >= 0):
                raise ValueError(f"RewardWeights.{f.name} must be finite and >= 0, "
                                 f"got {value!r}")
        if self.c_near <= 0 or self.c_far <= 0:
            raise ValueError(f"RewardWeights.c_near and c_far must be > 0 (m), got "
                             f"{self.c_near!r}, {self.c_far!r}")
        if self.far_share > 1:
            raise ValueError(f"RewardWeights.far_share must lie in [0, 1], "
                             f"got {self.far_share!r}")


def tracking_gain(w: RewardWeights, ct: float) -> float:
    """g(ct) in [0, 1]: the two-Gaussian closeness of the cross-track error ``ct`` (m)."""
    b = w.far_share
    a_near, a_far = ct / w.c_near, ct / w.c_far
    return (1.0 - b) * math.exp(-a_near * a_near) + b * math.exp(-a_far * a_far)


def reward_terms(
    w: RewardWeights, *, h: float, v_d: float, ds: float, ct: float, heading_error: float,
    omega_norm: float, d_omega_cmd_norm: float, new_damage: int, failed: bool,
) -> dict[str, float]:
    """The reward terms of one control step of ``h`` seconds; the reward is their sum.

    Args:
        h: the control period (s); v_d: the desired speed (m/s); ds: the arc length
        gained along the row this step (m); ct: the cross-track error (m);
        heading_error: the heading error (rad); omega_norm: the applied omega over
        omega_max; d_omega_cmd_norm: the change of the commanded omega since the last
        step, over omega_max; new_damage: plants newly damaged; failed: the episode
        terminated this step.
    """
    progress = ds / (v_d * h)
    progress = 0.0 if progress < 0.0 else (1.0 if progress > 1.0 else progress)
    return {
        "tracking": w.tracking * progress * tracking_gain(w, ct),
        "heading": -w.heading * heading_error * heading_error,
        "effort": -w.effort * omega_norm * omega_norm,
        "smoothness": -w.smoothness * d_omega_cmd_norm * d_omega_cmd_norm,
        "damage": -w.damage * new_damage,
        "termination": -w.termination if failed else 0.0,
    }


def zero_terms() -> dict[str, float]:
    """Every term at 0.0 (the reset ``info["reward_terms"]``), the keys of :data:`TERMS`."""
    return dict.fromkeys(TERMS, 0.0)
