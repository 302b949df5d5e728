"""recognize(): a whole recording and live windows cut from it give every time the same scores and labels."""

from __future__ import annotations

from pathlib import Path
from typing import Any, ClassVar

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from hara.data.inputs import SEQUENCE, WINDOW_MARGIN_S, InputKind, ModelInputs
from hara.errors import HaraInputError
from hara.features import SequenceInputs
from hara.models import ModelState, Recognizer, create, register
from hara.recognition import label_scores, live_window, recognize, smoother_for
from hara.recording import Recording
from hara.recording_file import read_recording
from hara.smoothing import HmmSmoother


@register("test_sequence_linear")
class SequenceLinear(Recognizer):
    """Decision values linear in the mean object and gaze values of a sequence (reads every step)."""

    input_kind: ClassVar[InputKind] = SEQUENCE
    score_kind = "decision"

    def __init__(self, *, seed: int = 0) -> None:
        self.seed = seed

    def _fit(self, inputs: ModelInputs, label_ids: Any, *, validation: Any, progress: Any) -> None:
        assert isinstance(inputs, SequenceInputs)
        width = inputs.objects.shape[-1] * inputs.objects.shape[-2] + inputs.gaze.shape[-1]
        self.weights_ = np.random.default_rng(self.seed).normal(size=(width, self.classes_.size))

    def _scores(self, inputs: ModelInputs) -> Any:
        assert isinstance(inputs, SequenceInputs)
        steps = inputs.objects.reshape(inputs.objects.shape[0], inputs.objects.shape[1], -1)
        features = np.concatenate([steps, inputs.gaze], axis=-1).astype(np.float64)
        weights = np.linspace(0.5, 1.5, features.shape[1])[None, :, None]  # later steps count more
        return (features * weights).mean(axis=1) @ self.weights_

    def _get_state(self) -> ModelState:
        return ModelState(arrays={"weights": self.weights_})

    def _set_state(self, state: ModelState, *, source: str) -> None:
        self.weights_ = state.arrays["weights"]


@pytest.fixture(scope="module")
def session(sim_dir: Path) -> Recording:
    return read_recording(sim_dir / "session_000.h5")


@pytest.fixture(scope="module")
def models(sim_split) -> dict[str, Recognizer]:  # noqa: ANN001
    train = sim_split.train.subset(np.arange(0, len(sim_split.train), 2))
    return {
        "hgb": create("hgb", max_iter=8, max_leaf_nodes=8).fit(train),
        "svm_nogaze": create("svm_nogaze").fit(train),
        "test_sequence_linear": create("test_sequence_linear").fit(train),
    }


@pytest.fixture(scope="module")
def hmm(sim_split) -> HmmSmoother:  # noqa: ANN001
    return smoother_for(sim_split.train)


def _grid(session: Recording) -> np.ndarray:
    return np.round(np.arange(1.0, float(session.times_s[-1]), 0.1), 6)


#: How closely a model's scores of one sample repeat in another batch: exactly for models that
#: score in float64 (trees, the linear test model), to float32 rounding for the SVM's kernel
#: (BLAS takes another path for one row than for many). Its squared distances are
#: |x|^2 + |v|^2 - 2 x.v in float32 with |x|^2 of several hundred (684 standardized features),
#: so they carry absolute errors near 1e-4; a batch of 10 and a single row differed by 4.4e-5
#: in a decision value of 3.0 (hypothesis found it; 1e-5 was too tight for float32).
SCORE_TOLERANCE = {"hgb": 1e-9, "test_sequence_linear": 1e-9, "svm_nogaze": 2e-4}


@settings(max_examples=12, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(data=st.data())
@pytest.mark.parametrize("name", ["hgb", "svm_nogaze", "test_sequence_linear"])
def test_live_windows_give_what_the_whole_recording_gives(name, data, session, models, hmm):
    model = models[name]
    kind = model.input_kind
    grid = _grid(session)
    start = data.draw(st.integers(0, grid.size - 12), label="first cut")
    count = data.draw(st.integers(1, 10), label="cuts")
    times = grid[start:start + count]
    off_grid = data.draw(st.floats(0.0, 0.099), label="offset of the cuts from the 10 Hz grid")
    times = times + off_grid
    whole = recognize(model, session, times, smoother=hmm.online(score_kind=model.score_kind))
    whole_inputs = kind.compute(session, times)
    online = hmm.online(score_kind=model.score_kind)
    tolerance = SCORE_TOLERANCE[name]
    for i, t in enumerate(times):
        window = live_window(session, float(t), model)
        assert window.times_s[0] >= t - kind.reach_s - WINDOW_MARGIN_S  # it is a short window
        inputs = kind.compute(window, [t])
        for field in ("values", "valid") if hasattr(inputs, "values") else ("objects", "joints", "gaze", "gaze_valid"):
            np.testing.assert_array_equal(getattr(inputs, field)[0], getattr(whole_inputs, field)[i])
        live = recognize(model, window, [t], smoother=online)
        np.testing.assert_allclose(live.scores[0], whole.scores[i], rtol=tolerance, atol=tolerance)
        np.testing.assert_allclose(live.posteriors[0], whole.posteriors[i], rtol=tolerance, atol=tolerance)
        ranked = np.sort(whole.posteriors[i])
        if ranked[-1] - ranked[-2] > 10 * tolerance:  # a label only flips on a tie
            assert live.label_ids[0] == whole.label_ids[i]


@pytest.mark.parametrize("name", ["svm_nogaze", "test_sequence_linear"])
def test_a_window_holding_nothing_after_the_time_is_enough_without_future_gaze(name, session, models):
    # A live ring buffer at time t holds no frame after t. Models that read no gaze (the 432
    # vector) see exactly what the whole recording shows; the sequences read gaze only at
    # their step frames, where the newest step holds the newest sample as a live stream does.
    model = models[name]
    for t in _grid(session)[::97]:
        strict = session.window(t - model.input_kind.reach_s - WINDOW_MARGIN_S, t + 1e-9)
        whole = recognize(model, session, [t])
        live = recognize(model, strict, [t])
        if name == "svm_nogaze":
            np.testing.assert_allclose(live.scores, whole.scores, rtol=1e-9, atol=1e-9)
        else:
            assert live.scores.shape == whole.scores.shape and np.all(np.isfinite(live.scores))


def test_smoothing_online_and_offline_label_the_same_scores(session, models, hmm):
    model = models["hgb"]
    times = _grid(session)
    raw = recognize(model, session, times)
    np.testing.assert_array_equal(raw.label_ids, np.argmax(raw.scores, axis=1))
    assert raw.posteriors is None
    viterbi = recognize(model, session, times, smoother=hmm)
    np.testing.assert_array_equal(viterbi.label_ids, hmm.smooth(raw.scores, score_kind="probability"))
    online = recognize(model, session, times, smoother=hmm.online(score_kind="probability"))
    np.testing.assert_allclose(online.posteriors, hmm.filter(raw.scores, score_kind="probability"))
    np.testing.assert_array_equal(online.label_ids, np.argmax(online.posteriors, axis=1))
    np.testing.assert_allclose(online.confidence, online.posteriors.max(axis=1))
    # Both smoothers change fewer labels between neighbours than the raw arg-max does.
    changes = [int(np.count_nonzero(np.diff(r.label_ids))) for r in (raw, viterbi, online)]
    assert changes[1] <= changes[0] and changes[2] <= changes[0]
    again = label_scores(times, raw.scores, score_kind="probability", smoother=hmm)
    np.testing.assert_array_equal(again.label_ids, viterbi.label_ids)


def test_bad_times_and_mismatched_smoothers_are_refused(session, models, hmm):
    model = models["hgb"]
    with pytest.raises(HaraInputError, match="strictly increasing, finite seconds"):
        recognize(model, session, [2.0, 1.0])
    with pytest.raises(HaraInputError, match="strictly increasing, finite seconds"):
        recognize(model, session, [np.nan])
    with pytest.raises(HaraInputError, match="The online smoother takes decision scores; the model gives probability"):
        recognize(model, session, [2.0], smoother=hmm.online(score_kind="decision"))
    with pytest.raises(HaraInputError, match="is not fitted yet"):
        recognize(create("hgb"), session, [2.0])


def test_every_10_hz_step_s_window_holds_what_its_gaze_interpolation_needs(session, models):
    # Through blinks too: the first valid gaze sample after a step decides whether the step has
    # gaze, however far after it lies.
    model = models["hgb"]
    times = _grid(session)[:400]
    whole = model.input_kind.compute(session, times)
    for i, t in enumerate(times):
        live = model.input_kind.compute(live_window(session, float(t), model), [t])
        np.testing.assert_array_equal(live.valid[0], whole.valid[i], err_msg=f"t={t}")
        np.testing.assert_array_equal(live.values[0], whole.values[i], err_msg=f"t={t}")
