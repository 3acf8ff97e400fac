"""Shared inputs of the 3D-scene tests: a small PH10-type head and a coarse default scene."""

import re

#: A PH10-type head with few index positions (A 60-105 deg in 15 deg steps, B in 45 deg steps),
#: so that exact windows in the 3D scene stay fast.
PH10_SUBSET_HEAD = """
[head]
name = "PH10 subset"
a_step_deg = 15.0
a_min_deg = 60.0
a_max_deg = 105.0
b_step_deg = 45.0
b_min_deg = -180.0
b_max_deg = 180.0
"""


def coarse_scene(text: str) -> str:
    """A scene file's text with the gear mesh's chordal tolerance at 0.004 mm (fast to build)."""
    return re.sub(r"chordal_tolerance_mm = [0-9.e-]+", "chordal_tolerance_mm = 0.004", text)
