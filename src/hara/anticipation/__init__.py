"""Anticipation: the activity about a second ahead, from sampled futures scored by a recognizer.

====================================================  ==================================================
:class:`Anticipator`                                  one step: sample, roll out, score, keep the best
:func:`anticipate_step`, :func:`anticipate_times`     the step every caller runs (seeded), and the one loop
:func:`sample_trajectories`, :class:`SamplerConfig`   the hand-made samplers of thesis 5.1
:class:`MotionLibrary`                                the data-driven sampler (training motion replayed)
:func:`rollout_recording`                             all rolled-out futures as one recording
====================================================  ==================================================

The evaluation of thesis 6.4 (and the direct baseline) is :mod:`hara.evaluation.anticipation`.
"""

from hara.anticipation.anticipator import (
    DEFAULT_HORIZON_S,
    DEFAULT_TOP_K,
    HORIZONS_S,
    AnticipatedActivity,
    Anticipation,
    Anticipator,
    RankedSteps,
    anticipate_step,
    anticipate_times,
    seed_for_time,
    thesis_sampler,
)
from hara.anticipation.rollout import future_times, input_offsets, rollout_recording
from hara.anticipation.samplers import ACTIVITIES, SamplerConfig, sample_trajectories
from hara.anticipation.state import Candidate, SceneState, lid_angle, scene_state
from hara.anticipation.trajectories import Trajectories, cubic_bezier

__all__ = [
    "ACTIVITIES", "DEFAULT_HORIZON_S", "DEFAULT_TOP_K", "HORIZONS_S", "AnticipatedActivity", "Anticipation",
    "Anticipator", "Candidate", "RankedSteps", "SamplerConfig", "SceneState", "Trajectories", "anticipate_step",
    "anticipate_times", "cubic_bezier", "future_times", "input_offsets", "lid_angle", "rollout_recording",
    "sample_trajectories", "scene_state", "seed_for_time", "thesis_sampler",
]


def __getattr__(name: str) -> object:
    # The motion library reads session files; import it on first use.
    if name == "MotionLibrary":
        from hara.anticipation.datadriven import MotionLibrary

        return MotionLibrary
    raise AttributeError(f"module 'hara.anticipation' has no attribute {name!r}")
