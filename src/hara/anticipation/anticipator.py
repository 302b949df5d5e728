"""The anticipator: sample futures, roll them out, score them with a recognizer, keep the best.

>>> from hara.anticipation import Anticipator
>>> anticipator = Anticipator(model)                       # any recognizer with per-class scores
>>> result = anticipator.anticipate(recording, time_s=42.0, seed=42_000)
>>> [(a.label, round(a.score, 2), a.object) for a in result.ranked]
[('placing', 1.93, 'cup'), ('pouring', 0.71, 'cup'), ('null', 0.2, None)]

One step batches every trajectory into one feature computation and one model call
(:func:`~hara.anticipation.rollout.rollout_recording`); :meth:`Anticipator.score_one_by_one`
is the same computation a trajectory at a time, to check the batch against.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field

import numpy as np
import numpy.typing as npt
from numpy.typing import NDArray

from hara.anticipation.labels import LabelSamplers, SamplerMap
from hara.anticipation.rollout import BLOCK_S, future_times, hand_poses, rollout_recording, rollout_svm_inputs
from hara.anticipation.samplers import SamplerConfig, sample_trajectories
from hara.anticipation.state import SceneState, scene_state
from hara.anticipation.trajectories import MOVES, Trajectories
from hara.data.inputs import ModelInputs, SvmKind, input_window
from hara.errors import HaraInputError
from hara.features.compiled import svm_features_of
from hara.jit import compiled_or_reference
from hara.models.base import Recognizer
from hara.predictions import AnticipationSeries
from hara.recording import Recording

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]

#: ``sampler(state, rng, times_s, horizon_s, activities) -> Trajectories``.
Sampler = Callable[[SceneState, np.random.Generator, FloatArray, float, tuple[str, ...]], Trajectories]
#: The horizons the evaluation is set up for, seconds (any positive one works).
HORIZONS_S: tuple[float, ...] = (0.5, 1.0, 2.0)
DEFAULT_HORIZON_S = 1.0
DEFAULT_TOP_K = 3
#: The stages of a step that :attr:`Anticipation.stages_s` times: the sampling of the futures, their
#: rollout, the features of the rolled-out futures, the scorer's call and the prior's (features and call).
STAGES = ("sample", "rollout", "features", "score", "prior")
#: Probabilities are floored here before their logarithm.
_PROBABILITY_FLOOR = 1e-6


def thesis_sampler(config: SamplerConfig | None = None) -> Sampler:
    """The hand-made samplers of thesis 5.1 as a :data:`Sampler` (``config`` default: :class:`SamplerConfig`)."""
    config = config or SamplerConfig()

    def sample(state: SceneState, rng: np.random.Generator, times_s: FloatArray, horizon_s: float,
               activities: tuple[str, ...]) -> Trajectories:
        return sample_trajectories(state, rng, times_s, horizon_s, config, activities)

    return sample


@dataclass(frozen=True)
class AnticipatedActivity:
    """One of the best futures.

    Attributes
    ----------
    label : str
        In the scoring model's label vocabulary.
    score : float
        The model's score of ``label`` for the rolled-out future.
    object : str or None
        The object the activity is about (None for null).
    hand : str or None
        The moving hand's joint name.
    times_s : ndarray, shape (F,)
        Seconds after now.
    object_poses, hand_poses : ndarray, shape (F, 7), or None
        The moving object's and the hand's poses (position, quaternion x y z w).
    label_id : int
        ``label`` in the model's vocabulary.
    object_index, hand_index : int
        ``object`` on the scene's object axis and ``hand`` on the joint axis; -1 for none.
    """

    label: str
    score: float
    object: str | None
    hand: str | None
    times_s: FloatArray
    object_poses: FloatArray | None
    hand_poses: FloatArray | None
    label_id: int = -1
    object_index: int = -1
    hand_index: int = -1


@dataclass(frozen=True)
class Anticipation:
    """The outcome of one anticipation step.

    Attributes
    ----------
    time_s, horizon_s : float
    ranked : tuple of AnticipatedActivity
        The best trajectories, best first (one per label unless the anticipator keeps duplicates).
    trajectories : Trajectories
        Every sampled trajectory.
    label_ids : ndarray of int64, shape (K,)
        Each trajectory's label in the model's vocabulary.
    scores : ndarray, shape (K,)
        Each trajectory's score of its own label.
    """

    time_s: float
    horizon_s: float
    ranked: tuple[AnticipatedActivity, ...]
    trajectories: Trajectories
    label_ids: IntArray
    scores: FloatArray
    #: Seconds the step spent in each stage (:data:`STAGES`), as :meth:`Anticipator.anticipate` measured them.
    stages_s: Mapping[str, float] = field(default_factory=dict)

    @property
    def labels(self) -> tuple[str, ...]:
        return tuple(a.label for a in self.ranked)

    def ranked_label_ids(self, *, distinct: bool = True) -> IntArray:
        """Label ids of all trajectories, best first; with ``distinct`` each label once."""
        order = np.argsort(-self.scores, kind="stable")
        ids = self.label_ids[order]
        if not distinct:
            return ids
        _, first = np.unique(ids, return_index=True)
        return ids[np.sort(first)]


class Anticipator:
    """Anticipates the activity ``horizon_s`` ahead with a recognizer as the scorer.

    Parameters
    ----------
    model : Recognizer
        A fitted recognizer; its per-class scores rank the trajectories.
    horizon_s : float
        How far ahead (default 1 s, the thesis's).
    top_k : int
        How many futures :attr:`Anticipation.ranked` holds (default 3).
    sampler : Sampler, optional
        Default: the thesis's samplers (:func:`thesis_sampler`); or a
        :class:`~hara.anticipation.datadriven.MotionLibrary`.
    distinct : bool
        Rank the best trajectory of each label (default), rather than trajectories, so that
        the top k are k different activities.
    prior : Recognizer, optional
        Not in the thesis: a direct anticipation model (trained on the label ``horizon_s``
        later, probabilities) whose belief about the future, from the current inputs,
        weighs each trajectory. Then ``model`` must give probabilities too, and a
        trajectory of label y scores ``log p_model(y | its future) + log p_prior(y | now)
        - log class_prior(y)``: the two models' evidence combined as independent, each
        with the label frequencies divided out once (no weight to tune).
    class_prior : array_like, shape (L,), optional
        The label frequencies of the prior's training data (default: uniform). A label of
        frequency 0 (which the prior never saw) keeps the prior's floored belief undivided.
    sampler_map : SamplerMap, optional
        A lab's labels mapped onto the thesis's samplers (default: the thesis's labels by
        name). :attr:`uncovered` lists the labels no sampler stands for.
    """

    def __init__(self, model: Recognizer, *, horizon_s: float = DEFAULT_HORIZON_S, top_k: int = DEFAULT_TOP_K,
                 sampler: Sampler | None = None, distinct: bool = True, prior: Recognizer | None = None,
                 class_prior: npt.ArrayLike | None = None, sampler_map: SamplerMap | None = None) -> None:
        if not np.isfinite(horizon_s) or horizon_s <= 0:
            raise HaraInputError(f"The anticipation horizon must be a positive number of seconds. Got {horizon_s!r}.")
        if top_k < 1:
            raise HaraInputError(f"top_k must be at least 1. Got {top_k!r}.")
        if getattr(model, "vocabulary_", None) is None:
            raise HaraInputError(f"The model {model.name!r} is not fitted; train it before anticipating with it.")
        self.model = model
        self.horizon_s = float(horizon_s)
        self.top_k = int(top_k)
        self.sampler = sampler or thesis_sampler()
        self.distinct = distinct
        vocabulary = model.vocabulary_
        self.label_samplers = LabelSamplers.of(vocabulary, sampler_map)
        self.activities: tuple[str, ...] = self.label_samplers.activities
        self._label_index = {name: i for i, name in enumerate(vocabulary.names)}
        self.times_s = future_times(self.horizon_s)
        self.prior = prior
        self._log_class_prior = np.zeros(len(vocabulary))
        if prior is not None:
            if model.score_kind != "probability" or prior.score_kind != "probability":
                raise HaraInputError(f"Weighing trajectories by a prior needs probabilities from both models; "
                                     f"{model.name!r} gives {model.score_kind} scores and {prior.name!r} "
                                     f"{prior.score_kind} scores.")
            if tuple(prior.vocabulary_.names) != tuple(vocabulary.names):
                raise HaraInputError(f"The prior {prior.name!r} knows the labels {list(prior.vocabulary_.names)}; "
                                     f"the scorer {list(vocabulary.names)}.")
            if class_prior is not None:
                frequencies = np.asarray(class_prior, dtype=np.float64)
                if frequencies.shape != (len(vocabulary),) or np.any(frequencies < 0) or frequencies.sum() <= 0:
                    raise HaraInputError(f"class_prior needs {len(vocabulary)} non-negative frequencies.")
                # A label the prior's data never shows has no frequency to divide out: the prior's
                # (floored) belief in it stands, so it ranks low, as the prior alone ranks it.
                # (Dividing the floor by the floor made such labels neutral: ahead of every label
                # the prior believes less than its frequency, garbage on a lab's vocabulary.)
                shares = frequencies / frequencies.sum()
                self._log_class_prior = np.where(shares > 0, np.log(np.maximum(shares, _PROBABILITY_FLOOR)), 0.0)

    @property
    def uncovered(self) -> tuple[str, ...]:
        """The model's labels (not the background) that the thesis's samplers have no futures of."""
        return self.label_samplers.uncovered

    def label_ids(self, trajectories: Trajectories) -> IntArray:
        """The model's label id of each trajectory (named by :meth:`sample`), -1 for a name it does not know."""
        return np.array([self._label_index.get(a, -1) for a in trajectories.activities], dtype=np.int64)

    def sample(self, recording: Recording, time_s: float, rng: np.random.Generator) -> tuple[SceneState, Trajectories]:
        """The state at ``time_s`` and the sampled futures, each named by the label it is scored as."""
        state = scene_state(recording, time_s)
        trajectories = self.sampler(state, rng, self.times_s, self.horizon_s, self.activities)
        return state, self.label_samplers.relabel(trajectories, self.model.vocabulary_)

    def score(self, recording: Recording, state: SceneState, trajectories: Trajectories, *,
              stages_s: dict[str, float] | None = None) -> FloatArray:
        """Each trajectory's score of its own label, in one feature computation and one model call, shape (K,).

        ``stages_s``, when given, receives the seconds spent in the rollout, features, score and prior stages.
        """
        if len(trajectories) == 0:
            return np.zeros(0)
        clock = time.perf_counter
        started = clock()
        times: dict[str, float] = {}
        kind = self.model.input_kind

        def reference() -> ModelInputs:
            rolled, sample_times = rollout_recording(recording, state, trajectories, self.horizon_s)
            times["rolled_out"] = clock()
            return kind.compute(rolled, sample_times)

        def compiled() -> ModelInputs:
            assert isinstance(kind, SvmKind)
            arrays = rollout_svm_inputs(recording, state, trajectories, self.horizon_s, gaze=kind.gaze)
            times["rolled_out"] = clock()
            features = svm_features_of(arrays, block_s=BLOCK_S, horizon_s=self.horizon_s)
            return (features if kind.gaze else features.without_gaze()).as_float32()

        if isinstance(kind, SvmKind):  # the compiled step: no rolled-out recording, one kernel call
            inputs = compiled_or_reference("svm_features", compiled, reference)
        else:
            inputs = reference()
        computed = clock()
        rolled_out = times["rolled_out"]
        own = self._own(self.model.scores(inputs), trajectories)
        scored = clock()
        out = self._weighed(recording, state, own, trajectories)
        if stages_s is not None:
            stages_s.update(rollout=rolled_out - started, features=computed - rolled_out, score=scored - computed,
                            prior=clock() - scored if self.prior is not None else 0.0)
        return out

    def _weighed(self, recording: Recording, state: SceneState, own: FloatArray, trajectories: Trajectories) -> FloatArray:
        """The own-label scores, combined with the prior's belief when there is a prior."""
        if self.prior is None:
            return own
        belief = self.prior.scores(current_inputs(self.prior, recording, state.time_s))[0]
        ids = self.label_ids(trajectories)
        log_belief = np.log(np.maximum(belief, _PROBABILITY_FLOOR)) - self._log_class_prior
        out: FloatArray = np.log(np.maximum(own, _PROBABILITY_FLOOR)) + np.where(ids >= 0, log_belief[ids], -np.inf)
        return out

    def score_one_by_one(self, recording: Recording, state: SceneState, trajectories: Trajectories) -> FloatArray:
        """As :meth:`score`, one rollout and one feature computation per trajectory (the reference path)."""
        if len(trajectories) == 0:
            return np.zeros(0)
        kind = self.model.input_kind
        parts = []
        for k in range(len(trajectories)):
            rolled, sample_times = rollout_recording(recording, state, trajectories.take([k]), self.horizon_s)
            parts.append(kind.compute(rolled, sample_times))
        own = self._own(self.model.scores(kind.concat(parts)), trajectories)
        return self._weighed(recording, state, own, trajectories)

    def _own(self, scores: FloatArray, trajectories: Trajectories) -> FloatArray:
        ids = self.label_ids(trajectories)
        own = scores[np.arange(ids.size), np.clip(ids, 0, None)]
        out: FloatArray = np.where(ids >= 0, own, -np.inf)
        return out

    def anticipate(self, recording: Recording, time_s: float | None = None, *,
                   seed: int | np.random.Generator | None = None) -> Anticipation:
        """The best futures from ``time_s`` (default: the newest frame, as in a live window).

        Parameters
        ----------
        recording : Recording
            A session or live window holding at least the last second before ``time_s``.
        time_s : float, optional
        seed : int or numpy.random.Generator, optional
            Seeds the sampling; the evaluation derives it from the time so that every
            model scores the same trajectories.
        """
        if time_s is None:
            if len(recording) == 0:
                raise HaraInputError("The recording has no frames to anticipate from.")
            time_s = float(recording.times_s[-1])
        started = time.perf_counter()
        rng = seed if isinstance(seed, np.random.Generator) else np.random.default_rng(seed)
        state, trajectories = self.sample(recording, float(time_s), rng)
        stages = {stage: 0.0 for stage in STAGES}
        stages["sample"] = time.perf_counter() - started
        scores = self.score(recording, state, trajectories, stages_s=stages)
        return self._result(state, trajectories, scores, stages)

    def _result(self, state: SceneState, trajectories: Trajectories, scores: FloatArray,
                stages_s: Mapping[str, float]) -> Anticipation:
        ids = self.label_ids(trajectories)
        order = np.argsort(-scores, kind="stable")
        if self.distinct:
            _, first = np.unique(ids[order], return_index=True)
            order = order[np.sort(first)]
        best = order[: self.top_k]
        hands = hand_poses(state, trajectories.take(best)) if best.size else np.zeros((0,) + trajectories.poses.shape[1:])
        scene, vocabulary = state.scene, self.model.vocabulary_
        ranked = []
        for row, k in enumerate(best):
            moves = MOVES[int(trajectories.moves[k])]
            obj, hand = int(trajectories.object_index[k]), int(trajectories.hand[k])
            ranked.append(AnticipatedActivity(
                label=vocabulary.names[int(ids[k])],
                score=float(scores[k]),
                object=scene.objects[obj].name if obj >= 0 else None,
                hand=scene.skeleton.joints[hand] if hand >= 0 else None,
                times_s=self.times_s,
                object_poses=trajectories.poses[k] if moves == "object" else None,
                hand_poses=hands[row] if moves != "nothing" else None,
                label_id=int(ids[k]),
                object_index=obj,
                hand_index=hand,
            ))
        return Anticipation(time_s=state.time_s, horizon_s=self.horizon_s, ranked=tuple(ranked),
                            trajectories=trajectories, label_ids=ids, scores=scores, stages_s=stages_s)


class RankedSteps:
    """The ranked futures of many anticipation steps as arrays, filled one step at a time.

    What a predictions file stores (:class:`hara.predictions.AnticipationSeries`): per step
    the k best labels and scores, the object or joint each moves, and its poses; and what the
    evaluation reads besides: the labels of the k best *trajectories* (labels may repeat, as
    the thesis counts), the number of trajectories and each step's latency.
    """

    def __init__(self, count: int, k: int, steps: int) -> None:
        self.ids = np.full((count, k), -1, dtype=np.int64)
        self.scores = np.full((count, k), np.nan)
        self.objects = np.full((count, k), -1, dtype=np.int64)
        self.joints = np.full((count, k), -1, dtype=np.int64)
        self.poses = np.full((count, k, steps, 7), np.nan)
        self.by_trajectory = np.full((count, k), -1, dtype=np.int64)
        self.trajectory_counts = np.zeros(count, dtype=np.int64)
        self.latency_s = np.zeros(count)
        #: How many labels each step's trajectories could rank.
        self.labels_possible = np.zeros(count, dtype=np.int64)

    def add(self, row: int, result: Anticipation, *, latency_s: float = 0.0) -> None:
        for rank, activity in enumerate(result.ranked):
            self.ids[row, rank] = activity.label_id
            self.scores[row, rank] = activity.score
            if activity.object_poses is not None:
                self.objects[row, rank] = activity.object_index
                self.poses[row, rank] = activity.object_poses
            elif activity.hand_poses is not None:
                self.joints[row, rank] = activity.hand_index
                self.poses[row, rank] = activity.hand_poses
        k = self.by_trajectory.shape[1]
        best = result.ranked_label_ids(distinct=False)[:k]
        self.by_trajectory[row, :best.size] = best
        self.trajectory_counts[row] = len(result.trajectories)
        self.labels_possible[row] = np.unique(result.label_ids[result.label_ids >= 0]).size
        self.latency_s[row] = latency_s

    def series(self, times_s: npt.ArrayLike, step_times_s: npt.ArrayLike) -> AnticipationSeries:
        """The steps as a predictions file's anticipation part."""
        return AnticipationSeries(times_s=np.asarray(times_s, dtype=np.float64),
                                  step_times_s=np.asarray(step_times_s, dtype=np.float64),
                                  label_ids=self.ids, scores=self.scores, object_index=self.objects,
                                  joint_index=self.joints, trajectories=self.poses)


def anticipate_step(anticipator: Anticipator, recording: Recording, time_s: float, *,
                    session: int = 0) -> Anticipation:
    """One anticipation step as every caller runs it: ``hara anticipate``, ``hara predict
    --anticipate`` and ``hara live`` (seeded by :func:`seed_for_time` of the time and session).

    Parameters
    ----------
    anticipator : Anticipator
    recording : Recording
        A whole session or a live window holding what the step reads before ``time_s``.
    time_s : float
        Seconds from the session start (any finite number; a live stream's first frames may precede 0).
    session : int
        The session's number (its index in an evaluated dataset; 0 for a single session or a stream).
    """
    return anticipator.anticipate(recording, time_s, seed=seed_for_time(time_s, session))


def anticipate_times(anticipator: Anticipator, recording_of: Callable[[int], Recording],
                     session_ids: npt.ArrayLike, times_s: npt.ArrayLike, *,
                     progress: Callable[[int, int], None] | None = None) -> RankedSteps:
    """The one loop over anticipation steps: :func:`anticipate_step` at each (session, time), in order.

    Parameters
    ----------
    anticipator : Anticipator
    recording_of : callable
        The recording of a session number (called once per step; cache there).
    session_ids : array_like of int, shape (S,)
    times_s : array_like, shape (S,)
        Seconds from each session's start.
    progress : callable, optional
        ``progress(done, total)`` after each step.

    Returns
    -------
    RankedSteps
        Each step's ranked futures, the labels of its best trajectories, its trajectory count
        and its latency (seconds of wall time: sampling, rollout, features, scoring).
    """
    sessions = np.asarray(session_ids, dtype=np.int64).reshape(-1)
    times = np.asarray(times_s, dtype=np.float64).reshape(-1)
    if sessions.size != times.size:
        raise HaraInputError(f"{sessions.size} session numbers for {times.size} anticipation times.")
    steps = RankedSteps(times.size, anticipator.top_k, anticipator.times_s.size)
    for row, (session, time_s) in enumerate(zip(sessions.tolist(), times.tolist(), strict=True)):
        recording = recording_of(session)
        start = time.perf_counter()
        result = anticipate_step(anticipator, recording, time_s, session=session)
        steps.add(row, result, latency_s=time.perf_counter() - start)
        if progress is not None:
            progress(row + 1, times.size)
    return steps


def current_inputs(model: Recognizer, recording: Recording, time_s: float) -> ModelInputs:
    """``model``'s inputs at ``time_s``, computed on the stretch of ``recording`` they read.

    The window reaches back as far as the model's input kind reads
    (:func:`~hara.data.inputs.input_window`), so the inputs equal those of the whole
    recording at a fraction of the cost.
    """
    kind = model.input_kind
    return kind.compute(input_window(recording, time_s, kind.reach_s), [time_s])


#: Step seeds are taken modulo this: every one is a valid, non-negative NumPy seed that fits an int64.
SEED_MODULUS = 2**63


def seed_for_time(time_s: npt.ArrayLike, session: int = 0) -> int:
    """The seed of the anticipation step at ``time_s`` of session number ``session``.

    ``(round(1000 time_s) + 1_000_003 session) mod 2**63``: the time in whole milliseconds, so
    every model (and every caller: the evaluation, ``hara predict``, ``hara live``) samples the
    same trajectories at the same time of the same session, and the sessions of a dataset
    differ. Valid for any finite time and any session number (a stream's first frames may
    precede its start: a negative time gives a seed just below 2**63).

    Raises
    ------
    HaraInputError
        For a time that is not a finite number.
    """
    value = float(np.asarray(time_s, dtype=np.float64))
    if not np.isfinite(value):
        raise HaraInputError(f"An anticipation step needs a finite time; got {value!r} s.")
    return (int(round(value * 1000.0)) + 1_000_003 * int(session)) % SEED_MODULUS
