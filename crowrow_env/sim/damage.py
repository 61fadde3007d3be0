"""Crop damage: a plant counts once when a wheel's ground contact passes over it.

Shared by both dynamics (PyBullet world and kinematic model), so that the two count
damage by the same rule. At each check the ground contact points of the four wheels
(the two drive wheels at the axle, the two castors at ``castor_x``), taken from the
planar pose (x, y, theta), are swept from their positions at the previous check; a plant
is damaged when a swept segment passes within ``radius + wheel_width / 2`` of its centre.

Cost: a row-structure test first rejects wheels that are mid-furrow now and were in the
same furrow at the last check (the normal case: the wheels run in the furrows), so a
check costs a few microseconds; only near a row are that row's plants scanned (by arc
length, with :func:`bisect.bisect_left`).
"""

from __future__ import annotations

import math
from bisect import bisect_left, bisect_right

import numpy as np

from crowrow_env.sim.field import Field


class DamageCounter:
    """Counts distinct plants run over by the wheels of a differential-drive robot.

    Args:
        field: the field (plants, rows).
        track: distance between the left and right wheel contacts (m).
        castor_x: x of the castor contacts in the robot frame (m, negative = behind).
        wheel_width: tyre width (m); a plant is hit within ``radius + wheel_width / 2``.
    """

    def __init__(self, field: Field, track: float, castor_x: float, wheel_width: float) -> None:
        self.field = field
        d2 = 0.5 * track
        self.contacts = ((0.0, d2), (0.0, -d2), (castor_x, d2), (castor_x, -d2))
        pl = field.plants
        cfg = field.cfg
        self.damaged = np.zeros(len(pl), dtype=bool)
        self.count = 0
        self._row_idx: list[list[int]] = []
        self._row_s: list[list[float]] = []
        for j in range(cfg.n_rows):
            idx = np.flatnonzero(pl.row == j)
            idx = idx[np.argsort(pl.s[idx], kind="stable")]
            self._row_idx.append(idx.tolist())
            self._row_s.append(pl.s[idx].tolist())
        self._px, self._py, self._pr = pl.x.tolist(), pl.y.tolist(), pl.radius.tolist()
        dev = np.abs(pl.lateral - field.row_offsets[pl.row]) if len(pl) else np.zeros(1)
        self._half_w = 0.5 * wheel_width
        self._reach = float(dev.max() + (pl.radius.max() if len(pl) else 0) + self._half_w)
        self._spacing, self._mid, self._nrows = cfg.row_spacing, field.followed_row, cfg.n_rows
        self._straight = cfg.shape == "straight" or (cfg.shape == "arc" and cfg.curvature == 0)
        self._empty = len(pl) == 0
        self.reset(0.0, 0.0, 0.0)

    def contact_points(self, x: float, y: float, th: float) -> list[tuple[float, float]]:
        """World (x, y) of the four wheel contacts for planar pose (x, y, th)."""
        c, s = math.cos(th), math.sin(th)
        return [(x + c * a - s * b, y + s * a + c * b) for a, b in self.contacts]

    def reset(self, x: float, y: float, th: float) -> None:
        """Clear the damage and start the sweep at pose (x, y, th)."""
        self.damaged[:] = False
        self._hit = [False] * len(self.damaged)  # mirror of ``damaged`` for the scan
        self.count = 0
        self._hints = [0, 0, 0, 0]
        self._prev = self.contact_points(x, y, th)
        self._furrow: list[int | None] = [None, None, None, None]

    def check(self, x: float, y: float, th: float) -> int:
        """Sweep the contacts from the last check to pose (x, y, th); returns the number of
        plants newly damaged."""
        if self._empty:
            return 0
        before = self.count
        now = self.contact_points(x, y, th)
        fld, spacing, mid, nrows = self.field, self._spacing, self._mid, self._nrows
        for k, (bx, by) in enumerate(now):
            if self._straight:
                ct, s_ = by, bx
            else:
                ct, _, s_, self._hints[k] = fld.project(bx, by, self._hints[k])
            j0 = math.floor(ct / spacing)
            r0 = ct - j0 * spacing  # in [0, spacing): distance to row j0, to j0 + 1
            # mid-furrow now and at the last check, in the same furrow: the swept
            # segment cannot have come near a row (the normal case)
            safe = j0 if (r0 > self._reach and spacing - r0 > self._reach) else None
            was, self._furrow[k] = self._furrow[k], safe
            if safe is not None and safe == was:
                continue
            ax, ay = self._prev[k]
            travel = math.hypot(bx - ax, by - ay)
            reach = self._reach + travel
            for j in (j0, j0 + 1):  # the rows either side of the wheel
                if -mid <= j < nrows - mid and abs(ct - j * spacing) <= reach:
                    self._hit_row(j + mid, ax, ay, bx, by, s_, travel)
        self._prev = now
        return self.count - before

    def _hit_row(self, row: int, ax: float, ay: float, bx: float, by: float, s: float,
                 travel: float) -> None:
        """Mark plants of ``row`` within reach of the segment a-b (around arc length s)."""
        ss = self._row_s[row]
        w = self._reach + travel
        lo, hi = bisect_left(ss, s - w - 0.1), bisect_right(ss, s + w + 0.1)
        ex, ey = bx - ax, by - ay
        L2 = ex * ex + ey * ey
        idx = self._row_idx[row]
        hit = self._hit
        for m in range(lo, hi):
            i = idx[m]
            if hit[i]:
                continue
            px, py = self._px[i], self._py[i]
            t = 0.0 if L2 == 0 else min(max(((px - ax) * ex + (py - ay) * ey) / L2, 0.0), 1.0)
            dx, dy = px - (ax + t * ex), py - (ay + t * ey)
            r = self._pr[i] + self._half_w
            if dx * dx + dy * dy <= r * r:
                hit[i] = True
                self.damaged[i] = True
                self.count += 1
