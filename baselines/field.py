"""The paper's laws with the field options on: the approach bound
(``approach_max = 0.5`` rad, :mod:`baselines.approach`), the lost-row search
(``lost_row = "search"``) and the row-gain supervisor (``gain_adapt = True``, see
:class:`~baselines.controller.FeatureController`). Specs ``baselines:FieldRIBVS`` and
``baselines:FieldUVC``.

On the ``paper`` scenario's start the approach angle stays below about 0.2 rad, so the
bound never acts there; the search acts only once the row has been out of view for
``search_delay`` (0.2 s); the supervisor leaves the gain at 1 while the applied omega's
mean absolute deviation stays under 0.05 rad/s, as in steady following.
"""

from __future__ import annotations

from typing import Any

from baselines.ribvs import RIBVS
from baselines.uvc import UVC

FIELD_OPTIONS = {"approach_max": 0.5, "lost_row": "search", "gain_adapt": True}


class FieldRIBVS(RIBVS):
    """rIBVS with ``approach_max = 0.5``, ``lost_row = "search"`` and
    ``gain_adapt = True`` by default."""

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        super().__init__(*args, **{**FIELD_OPTIONS, **kwargs})


class FieldUVC(UVC):
    """UVC with ``approach_max = 0.5``, ``lost_row = "search"`` and
    ``gain_adapt = True`` by default."""

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        super().__init__(*args, **{**FIELD_OPTIONS, **kwargs})
