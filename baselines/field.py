"""The paper's laws with the field options on: the approach bound
(``approach_max = 0.5`` rad, :mod:`baselines.approach`) and the lost-row search
(``lost_row = "search"``). Specs ``baselines:FieldRIBVS`` and ``baselines:FieldUVC``.

On the ``paper`` scenario's start the approach angle stays below about 0.2 rad, so the
bound never acts there; the search acts only once the row has been out of view for
``search_delay`` (0.2 s).
"""

from __future__ import annotations

from baselines.ribvs import RIBVS
from baselines.uvc import UVC

FIELD_OPTIONS = {"approach_max": 0.5, "lost_row": "search"}


class FieldRIBVS(RIBVS):
    """rIBVS with ``approach_max = 0.5`` and ``lost_row = "search"`` by default."""

    def __init__(self, *args: object, **kwargs: object) -> None:
        super().__init__(*args, **{**FIELD_OPTIONS, **kwargs})  # type: ignore[arg-type]


class FieldUVC(UVC):
    """UVC with ``approach_max = 0.5`` and ``lost_row = "search"`` by default."""

    def __init__(self, *args: object, **kwargs: object) -> None:
        super().__init__(*args, **{**FIELD_OPTIONS, **kwargs})  # type: ignore[arg-type]
