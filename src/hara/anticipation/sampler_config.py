"""What the hand-made samplers of thesis 5.1 take: their numbers, activities and curve parameter.

Apart from :mod:`hara.anticipation.samplers` so that the samplers and their compiled twin
(:mod:`hara.anticipation.compiled_samplers`) share them without importing each other.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import numpy.typing as npt
from numpy.typing import NDArray

FloatArray = NDArray[np.float64]

#: The activities the samplers produce, in sampling order.
ACTIVITIES: tuple[str, ...] = ("reaching", "placing", "drinking", "pouring", "scrubbing", "opening", "closing", "null")
#: Which object property makes which activities possible (thesis 5.1).
ACTIVITIES_OF_PROPERTY: dict[str, tuple[str, ...]] = {
    "movable": ("placing",),
    "drinkable": ("drinking",),
    "pourable": ("pouring",),
    "scrubber": ("scrubbing",),
    "openable": ("opening", "closing"),
}
#: Faces of movable objects a hand reaches for (the top and bottom are not held).
SIDE_FACES: tuple[str, ...] = ("+x", "-x", "+y", "-y")


@dataclass(frozen=True)
class SamplerConfig:
    """The numbers of thesis 5.1 (and the few the thesis leaves open, chosen here).

    Attributes
    ----------
    samples_per_activity : int
        Trajectories per possible activity (the thesis: 5).
    reach_offset_m : float
        A reaching target lies this far out from the sampled cell along its normal.
    bezier_normal_m : float
        Length of the target surface normal added to the end point for the second inner
        control point.
    mouth_forward_m, mouth_below_m : float
        The drinking target in front of (towards the cup) and below the head joint.
    drink_position_std_m, drink_tilt_deg, drink_tilt_std_deg : float
    pour_range_m, pour_height_m, pour_spread, pour_tilt_deg, pour_tilt_std_deg : float
        Containers within ``pour_range_m``; the cup centre ``pour_height_m`` above the
        container's top, jittered by ``pour_spread`` times the container's smaller width.
    scrub_range_m : float
    scrub_points : int
        Stroke points per scrubbing trajectory.
    scrub_plane_elevation_deg, scrub_elevation_std_deg : float
        Scrubber elevation over planes, and the spread of every elevation.
    lid_closed_deg : float
        Closing is possible while the lid is opened more than this.
    always_reach : bool
        Not in the thesis: sample reaching also while a hand is near a candidate object
        (the hand may let go and reach for the next one). The thesis (False) samples
        reaching only when no candidate object is near any hand.
    """

    samples_per_activity: int = 5
    reach_offset_m: float = 0.05
    bezier_normal_m: float = 0.10
    mouth_forward_m: float = 0.12
    mouth_below_m: float = 0.08
    drink_position_std_m: float = 0.03
    drink_tilt_deg: float = 90.0
    drink_tilt_std_deg: float = 5.0
    pour_range_m: float = 1.0
    pour_height_m: float = 0.10
    pour_spread: float = 0.25
    pour_tilt_deg: float = 145.0
    pour_tilt_std_deg: float = 10.0
    scrub_range_m: float = 1.0
    scrub_points: int = 6
    scrub_plane_elevation_deg: float = 45.0
    scrub_elevation_std_deg: float = 5.0
    lid_closed_deg: float = 5.0
    always_reach: bool = False


def curve_parameter(times_s: npt.ArrayLike, horizon_s: float) -> FloatArray:
    """``time / horizon`` clipped to [0, 1], shape (F,)."""
    out: FloatArray = np.clip(np.asarray(times_s, dtype=np.float64) / horizon_s, 0.0, 1.0)
    return out
