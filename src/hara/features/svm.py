"""The SVM feature vector: 684 columns with gaze, 432 without (thesis 4.1, DESIGN.md 5).

At each sample time ``t`` (the frame at or before it):

* Primaries: the 3 objects nearest the gaze ray (by gaze distance), the 3 nearest the left
  hand and the 3 nearest the right hand (by hand distance). Every object may be a primary,
  the static tables included (scrubbing and placing act on them; the properties tell the
  model what the object is), and one object may fill slots of several groups. An object
  without a defined distance (untracked, behind the eye, no gaze, no hand) is not chosen;
  a slot left without an object is empty.
* References: per primary, the 3 nearest *other* objects by corner distance (the primary's
  corners to the other box).
* Ties (equal distances, common when the gaze ray passes through several boxes or a hand
  or corner lies inside boxes) go to the box the gaze ray enters first, the object whose
  centre is nearer to the hand, or the reference whose centre is nearer to the primary's
  centre; then to the lower scene index.
* Temporal changes follow the objects chosen at ``t``: the change of ``rhand1.head_dist``
  over 500 ms is that object's head distance at ``t`` minus its head distance at
  ``t - 500 ms``, scaled (see :mod:`hara.features.frames`), whoever was nearest then.

Missing values (NaN features, empty slots, frames before the start) are 0 in
:attr:`SvmFeatures.values`, with False in the same place of :attr:`SvmFeatures.valid`.
A live window and a whole recording share one code path: a window that reaches back
``max(LAGS_S)`` before a sample time (:mod:`hara.data.inputs`) gives that time the row the
whole recording gives it.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
import numpy.typing as npt
from numpy.typing import NDArray

from hara.errors import HaraInputError
from hara.features.frames import (
    LAGS_S,
    change_scales,
    check_sample_times,
    frame_geometry,
    gaze_at_frames,
    lagged_frame_indices,
    scene_constants,
)
from hara.features.objects import ObjectMeasures, object_measures, pair_measures, selected_pair_measures
from hara.features.schema import (
    OBJECT_FEATURE_NAMES,
    PAIR_FEATURE_NAMES,
    PRIMARIES_PER_GROUP,
    REFERENCES_PER_PRIMARY,
    FeatureSchema,
    svm_schema,
)
from hara.recording import Recording

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]

#: Samples per vectorized block: bounds memory (some 10 MB of temporaries for 9 objects).
DEFAULT_CHUNK_SAMPLES = 512
#: Blocks of at most this many samples compute all pairs at every frame they read.
_ALL_PAIRS_MAX_SAMPLES = 16


@dataclass(frozen=True)
class SvmFeatures:
    """SVM feature vectors at sample times: the one representation of them, computed, cached or
    read from a feature file, and the input of the SVM-vector models.

    Attributes
    ----------
    times_s : ndarray, shape (S,)
        The sample times, seconds from the session start.
    values : ndarray of float64 or float32, shape (S, D)
        Features, 0 where missing; columns named by ``schema``. :func:`svm_features` computes
        float64; the models read float32 (``as_float32``), which the cache and feature files store.
    valid : ndarray of bool, shape (S, D)
        False where a value is missing.
    schema : FeatureSchema
    primaries : ndarray of int64, shape (S, P), or None
        Scene index of the object in each primary slot (``schema``'s slot order), -1 for an
        empty slot; None when the vectors came without them (a matrix made in memory).
    references : ndarray of int64, shape (S, P, 3), or None
        Scene index of each primary's reference objects, -1 where empty.

    Raises
    ------
    HaraInputError
        When the shapes disagree with each other or with the schema.
    """

    times_s: FloatArray
    values: NDArray[np.floating[Any]]
    valid: NDArray[np.bool_]
    schema: FeatureSchema
    primaries: IntArray | None = None
    references: IntArray | None = None

    def __post_init__(self) -> None:
        times = np.asarray(self.times_s, dtype=np.float64)
        values = np.asarray(self.values)
        valid = np.asarray(self.valid, dtype=bool)
        if times.ndim != 1 or values.shape != (times.size, len(self.schema)) or valid.shape != values.shape:
            raise HaraInputError(
                f"SVM features must have times (S,), values and valid (S, {len(self.schema)}) for the schema "
                f"{self.schema.name!r}. Got {times.shape}, {values.shape} and {valid.shape} instead."
            )
        if values.dtype not in (np.float32, np.float64):
            values = values.astype(np.float64)
        object.__setattr__(self, "times_s", times)
        object.__setattr__(self, "values", values)
        object.__setattr__(self, "valid", valid)
        for name in ("primaries", "references"):
            slots = getattr(self, name)
            if slots is not None:
                slots = np.asarray(slots, dtype=np.int64)
                if slots.shape[:1] != times.shape:
                    raise HaraInputError(f"SVM features' {name} need one row per sample. Got {slots.shape} instead.")
                object.__setattr__(self, name, slots)

    @classmethod
    def from_values(cls, values: npt.ArrayLike, *, gaze: bool = True, times_s: npt.ArrayLike | None = None) -> SvmFeatures:
        """Vectors given as a matrix (S, 684) or (S, 432), every value valid; times default to 0..S-1 s."""
        matrix = np.asarray(values, dtype=np.float32)
        rows = matrix.shape[0] if matrix.ndim else 0
        times = np.arange(rows, dtype=np.float64) if times_s is None else times_s
        return cls(times_s=np.asarray(times, dtype=np.float64), values=matrix, valid=np.ones(matrix.shape, dtype=bool),
                   schema=svm_schema(gaze=gaze))

    def __len__(self) -> int:
        return int(self.times_s.size)

    def as_float32(self) -> SvmFeatures:
        """The same vectors in float32, the precision the models read (no copy when they are already)."""
        if self.values.dtype == np.float32:
            return self
        return dataclasses.replace(self, values=self.values.astype(np.float32))

    @property
    def kind(self) -> str:
        """The input kind these vectors are: ``svm684`` or ``svm432`` (the schema's name)."""
        return self.schema.name

    def take(self, rows: npt.ArrayLike) -> SvmFeatures:
        """The samples ``rows`` (an integer index array or a boolean mask)."""
        index = np.asarray(rows)
        return dataclasses.replace(
            self,
            times_s=self.times_s[index],
            values=self.values[index],
            valid=self.valid[index],
            primaries=None if self.primaries is None else self.primaries[index],
            references=None if self.references is None else self.references[index],
        )

    @classmethod
    def concat(cls, parts: Sequence[SvmFeatures]) -> SvmFeatures:
        """The samples of several parts of one schema, one after the other.

        Raises
        ------
        HaraInputError
            When ``parts`` is empty or the schemas differ.
        """
        if not parts:
            raise HaraInputError("Cannot concatenate an empty list of SVM features.")
        first = parts[0]
        for part in parts[1:]:
            first.schema.require_same(part.schema, source="the first SVM features")
        slots = all(p.primaries is not None and p.references is not None for p in parts)
        return cls(
            times_s=np.concatenate([p.times_s for p in parts]),
            values=np.concatenate([p.values for p in parts]),
            valid=np.concatenate([p.valid for p in parts]),
            schema=first.schema,
            primaries=np.concatenate([p.primaries for p in parts]) if slots else None,  # type: ignore[misc]
            references=np.concatenate([p.references for p in parts]) if slots else None,  # type: ignore[misc]
        )

    def without_gaze(self) -> SvmFeatures:
        """The 432 vector: the hand slots without gaze distances (a column selection)."""
        target = svm_schema(gaze=False)
        if self.schema.columns == target.columns:
            return self
        columns = self.schema.indices(target.columns)
        slots = PRIMARIES_PER_GROUP
        return dataclasses.replace(
            self,
            values=self.values[:, columns],
            valid=self.valid[:, columns],
            schema=target,
            primaries=None if self.primaries is None else self.primaries[:, slots:],
            references=None if self.references is None else self.references[:, slots:],
        )


def svm_features(
    recording: Recording,
    sample_times_s: npt.ArrayLike,
    *,
    gaze: bool = True,
    chunk_samples: int = DEFAULT_CHUNK_SAMPLES,
) -> SvmFeatures:
    """The SVM vector at each sample time.

    Parameters
    ----------
    recording : Recording
        A whole session or a live window.
    sample_times_s : array_like, shape (S,)
        Seconds from the session start, any order. Each reads the frame at or before it;
        a time before the first frame gives an all-missing row.
    gaze : bool
        True gives the 684 vector, False the 432 vector without gaze (which reads no gaze).
    chunk_samples : int
        Samples computed together; only memory and speed depend on it.

    Returns
    -------
    SvmFeatures

    Raises
    ------
    HaraInputError
        When the sample times are not a 1-D array of finite numbers.
    """
    times = check_sample_times(sample_times_s)
    frames = lagged_frame_indices(recording.times_s, times)
    needed, needed_index = np.unique(frames, return_inverse=True)
    needed_index = needed_index.reshape(frames.shape)  # numpy 2.0 and 2.1 differ in this shape
    gaze_rays = gaze_at_frames(recording, needed) if gaze else None
    properties = scene_constants(recording.scene).properties
    schema = svm_schema(gaze=True)
    slots = 3 * PRIMARIES_PER_GROUP
    values = np.empty((times.size, len(schema)))
    valid = np.empty((times.size, len(schema)), dtype=bool)
    primaries = np.empty((times.size, slots), dtype=np.int64)
    references = np.empty((times.size, slots, REFERENCES_PER_PRIMARY), dtype=np.int64)
    step = max(1, chunk_samples)
    for start in range(0, times.size, step):
        block = slice(start, start + step)
        raw, primaries[block], references[block] = _svm_block(
            recording, needed, needed_index[block], gaze_rays, properties, whole=times.size <= step
        )
        np.isfinite(raw, out=valid[block])
        np.copyto(values[block], np.where(valid[block], raw, 0.0))
    features = SvmFeatures(
        times_s=times,
        values=values,
        valid=valid,
        schema=schema,
        primaries=primaries,
        references=references,
    )
    return features if gaze else features.without_gaze()


# --------------------------------------------------------------------------------------
# The vectorized block


def nearest_indices(keys: FloatArray, ties: FloatArray, count: int) -> IntArray:
    """Indices of the ``count`` smallest finite keys along the last axis.

    Ties go to the smaller ``ties`` value, then to the lower index. Slots without a
    finite key (too few candidates) get -1.

    Parameters
    ----------
    keys, ties : ndarray, shape (..., N)
    count : int

    Returns
    -------
    ndarray of int64, shape (..., count)
    """
    order = np.lexsort((ties, keys), axis=-1)[..., :count]  # NaN keys sort last
    candidates = np.add.reduce(np.isfinite(keys), axis=-1)[..., None]
    picked = np.where(np.arange(order.shape[-1]) < candidates, order, -1).astype(np.int64)
    missing = count - picked.shape[-1]
    if missing > 0:
        picked = np.concatenate([picked, np.full(picked.shape[:-1] + (missing,), -1, dtype=np.int64)], axis=-1)
    return picked


def _change_scales(is_angle: tuple[bool, ...]) -> FloatArray:
    """Scale of each lag's change (rows) for each feature (columns), shape (L, K)."""
    return np.stack([change_scales(is_angle=a) for a in is_angle], axis=-1)


#: Change scales of the primary features and of the reference features, in vector order.
_OBJECT_SCALES = _change_scales(tuple(name == "angle" for name in OBJECT_FEATURE_NAMES))
_PAIR_SCALES = _change_scales(tuple(name == "angle" for name in PAIR_FEATURE_NAMES))


def _with_changes(values: FloatArray, scales: FloatArray) -> FloatArray:
    """``(S, 1 + L, ..., K)`` values at t and the lags -> ``(S, ..., K, 1 + L)`` value and changes.

    ``scales`` (L, K) is the scale of each lag's change of each feature.
    """
    now, past = values[:, 0], values[:, 1:]
    changes = (now[:, None] - past) * scales.reshape((1, len(LAGS_S)) + (1,) * (now.ndim - 2) + (-1,))
    order = (0,) + tuple(range(2, changes.ndim)) + (1,)
    return np.concatenate([now[..., None], changes.transpose(order)], axis=-1)


def _svm_block(
    recording: Recording,
    needed: IntArray,
    needed_index: IntArray,
    gaze_rays: tuple[FloatArray, FloatArray] | None,
    properties: FloatArray,
    *,
    whole: bool,
) -> tuple[FloatArray, IntArray, IntArray]:
    """Raw 684 columns (NaN = missing), primaries and references of a block of samples.

    ``needed`` (U,) are all frames the samples read; ``needed_index`` (S, 1 + L) says which
    of them each sample of the block reads at t and at each lag; ``whole`` says that the
    block holds all samples.
    """
    if whole:  # the only block (a live window, say) reads every needed frame
        local, inverse = np.arange(needed.size), needed_index
    else:
        local, inverse = np.unique(needed_index, return_inverse=True)
        inverse = inverse.reshape(needed_index.shape)
    unique = needed[local]
    gaze = None if gaze_rays is None else (gaze_rays[0][local], gaze_rays[1][local])
    geom = frame_geometry(recording, unique, gaze=gaze, with_gaze=gaze_rays is not None)
    objects = object_measures(geom).values  # (8, U, N)
    now = inverse[:, 0]
    # All pairs at the sample frames (to choose references). A lag frame that is not itself a
    # sample frame (e.g. t - 250 ms at 10 Hz) gets just the chosen pairs, further down,
    # except in small blocks (a live window), where one call for all frames is quicker.
    if now.size <= _ALL_PAIRS_MAX_SAMPLES:
        pairs = pair_measures(geom).values  # (3, U, N, N)
        pair_row = np.arange(unique.size)
    else:
        pair_rows = np.unique(now)
        pairs = pair_measures(geom.rows(pair_rows)).values  # (3, U', N, N)
        pair_row = np.full(unique.size, -1, dtype=np.int64)
        pair_row[pair_rows] = np.arange(pair_rows.size)
    samples = now.size
    count = geom.half_sizes.shape[-1]
    slots = 3 * PRIMARIES_PER_GROUP
    if count == 0:  # nothing to gather from; every slot is empty
        raw = np.full((samples, len(svm_schema(gaze=True))), np.nan)
        return raw, np.full((samples, slots), -1, dtype=np.int64), np.full(
            (samples, slots, REFERENCES_PER_PRIMARY), -1, dtype=np.int64)

    # Primaries: per group (gaze, left hand, right hand), ranked at t.
    keys = objects[list(ObjectMeasures.GROUP_KEY_ROWS)][:, now]  # (3, S, N)
    ties = objects[list(ObjectMeasures.GROUP_TIE_ROWS)][:, now]
    primaries = nearest_indices(keys, ties, PRIMARIES_PER_GROUP).transpose(1, 0, 2).reshape(samples, slots)
    filled = primaries >= 0
    prim = np.maximum(primaries, 0)

    # References: the primary's row of the pair distances at t (flat gathers are quickest).
    rows_now = (pair_row[now][:, None] * count + prim).reshape(-1)
    row_keys = pairs[0].reshape(-1, count)[rows_now].reshape(samples, slots, count)
    row_ties = pairs[2].reshape(-1, count)[rows_now].reshape(samples, slots, count)
    row_keys = np.where(filled[:, :, None], row_keys, np.nan)
    references = nearest_indices(row_keys, row_ties, REFERENCES_PER_PRIMARY)  # (S, P, R)
    has_ref = references >= 0
    ref = np.maximum(references, 0)

    # Values at t and at the lags: objects (S, 1 + L, P, 5) and pairs (S, 1 + L, P, R, 2).
    object_values = objects[ObjectMeasures.FEATURE_ROWS].transpose(1, 2, 0).reshape(-1, 5)
    per_object = np.take(object_values, inverse[:, :, None] * count + prim[:, None, :], axis=0)
    object_block = _with_changes(per_object, _OBJECT_SCALES)
    object_block = np.where(filled[:, :, None, None], object_block, np.nan)  # (S, P, 5, 4)

    pair_values = pairs[:2].transpose(1, 2, 3, 0).reshape(-1, 2)
    rows = pair_row[inverse]  # (S, 1 + L), -1 where the frame has no all-pairs row
    flat = (np.maximum(rows, 0)[:, :, None, None] * count + prim[:, None, :, None]) * count + ref[:, None, :, :]
    per_pair = np.take(pair_values, flat, axis=0)
    sample, lag = np.nonzero(rows < 0)
    if sample.size:
        distance, angle = selected_pair_measures(
            geom, inverse[sample, lag][:, None, None], prim[sample][:, :, None], ref[sample]
        )
        per_pair[sample, lag, ..., 0] = distance
        per_pair[sample, lag, ..., 1] = angle
    pair_block = _with_changes(per_pair, _PAIR_SCALES)  # (S, P, R, 2, 4)
    pair_block = np.where(has_ref[..., None, None], pair_block, np.nan)

    primary_props = np.where(filled[..., None], properties[prim], np.nan)  # (S, P, 8)
    reference_props = np.where(has_ref[..., None], properties[ref], np.nan)  # (S, P, R, 8)
    reference_part = np.concatenate(
        [reference_props, pair_block.reshape(samples, slots, REFERENCES_PER_PRIMARY, -1)], axis=-1
    )
    raw = np.concatenate([
        primary_props,
        object_block.reshape(samples, slots, -1),
        reference_part.reshape(samples, slots, -1),
    ], axis=-1).reshape(samples, -1)
    return raw, primaries, references
