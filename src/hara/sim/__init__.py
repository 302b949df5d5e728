"""The simulated lab: an actor who follows a random recording script in the thesis's scene.

Sessions come out as labeled :class:`hara.recording.Recording` objects with motion capture at
120 Hz (objects and an upper-body skeleton), a raw ~200 Hz gaze stream and activity labels
whose statistics follow thesis Table 3.2; or, for sessions of any length (endless ones too),
as chunks (:func:`simulate_chunks`), which put together are the same recording.

>>> from hara.sim import simulate_session
>>> recording = simulate_session(duration_s=60.0, seed=1)  # doctest: +SKIP
"""

from hara.sim.actions import SimEvent
from hara.sim.chunks import ChunkTruth, SimChunk, SimulatedSession, simulate_chunks
from hara.sim.scenario import (
    ActivityMix,
    ActorSpec,
    GazeModel,
    Scenario,
    TablePlacement,
    Timing,
    TrackingNoise,
    load_scenario,
    parse_scenario,
)
from hara.sim.session import (
    SessionTruth,
    simulate,
    simulate_session,
    simulate_session_with_truth,
    simulated_dataset,
    write_simulated_session,
)

__all__ = [
    "ActivityMix",
    "ActorSpec",
    "ChunkTruth",
    "GazeModel",
    "Scenario",
    "SessionTruth",
    "SimChunk",
    "SimEvent",
    "SimulatedSession",
    "TablePlacement",
    "Timing",
    "TrackingNoise",
    "load_scenario",
    "parse_scenario",
    "simulate",
    "simulate_chunks",
    "simulate_session",
    "simulate_session_with_truth",
    "simulated_dataset",
    "write_simulated_session",
]
