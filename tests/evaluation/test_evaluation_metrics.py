"""Frame and segment metrics against scikit-learn and a literal port of MS-TCN's evaluation."""

from __future__ import annotations

import numpy as np
import pytest
from sklearn.metrics import confusion_matrix as sk_confusion
from sklearn.metrics import f1_score, precision_recall_fscore_support

from hara.data.metrics import confusion_matrix, frame_metrics, row_normalized
from hara.errors import HaraInputError
from hara.evaluation.metrics import edit_score, levenshtein, overlap_counts, segment_metrics, segments_of

# ---- the reference: MS-TCN's eval.py (Farha and Gall 2019), loops kept as written ----


def _ref_segments(labels, bg):
    out_labels, starts, ends = [], [], []
    last = labels[0]
    if labels[0] != bg:
        out_labels.append(labels[0])
        starts.append(0)
    for i in range(len(labels)):
        if labels[i] != last:
            if labels[i] != bg:
                out_labels.append(labels[i])
                starts.append(i)
            if last != bg:
                ends.append(i)
            last = labels[i]
    if last != bg:
        ends.append(len(labels))
    return out_labels, starts, ends


def _ref_levenshtein(p, y):
    d = np.zeros((len(p) + 1, len(y) + 1))
    d[:, 0] = np.arange(len(p) + 1)
    d[0, :] = np.arange(len(y) + 1)
    for j in range(1, len(y) + 1):
        for i in range(1, len(p) + 1):
            if y[j - 1] == p[i - 1]:
                d[i, j] = d[i - 1, j - 1]
            else:
                d[i, j] = min(d[i - 1, j] + 1, d[i, j - 1] + 1, d[i - 1, j - 1] + 1)
    return d[-1, -1]


def _ref_f_score(pred, true, overlap, bg):
    p_label, p_start, p_end = _ref_segments(pred, bg)
    y_label, y_start, y_end = _ref_segments(true, bg)
    tp = fp = 0
    hits = np.zeros(len(y_label))
    for j in range(len(p_label)):
        inter = np.minimum(p_end[j], y_end) - np.maximum(p_start[j], y_start)
        union = np.maximum(p_end[j], y_end) - np.minimum(p_start[j], y_start)
        iou = (1.0 * inter / union) * np.array([p_label[j] == y_label[x] for x in range(len(y_label))])
        idx = int(np.array(iou).argmax()) if len(y_label) else 0
        if len(y_label) and iou[idx] >= overlap and not hits[idx]:
            tp += 1
            hits[idx] = 1
        else:
            fp += 1
    return tp, fp, len(y_label) - int(hits.sum())


def _blocky(rng, n, labels):
    """Labels in runs of random length, like activities."""
    out, value = [], 0
    while len(out) < n:
        out += [value] * int(rng.integers(1, 25))
        value = int(rng.integers(0, labels))
    return np.array(out[:n])


def test_frame_metrics_match_scikit_learn():
    rng = np.random.default_rng(0)
    for _ in range(20):
        true = rng.integers(0, 6, 300)
        pred = np.where(rng.random(300) < 0.6, true, rng.integers(0, 6, 300))
        pred[pred == 5] = 4  # a label never predicted
        metrics = frame_metrics(true, pred, 8)  # 8 labels, 6 and 7 absent everywhere
        p, r, f, s = precision_recall_fscore_support(true, pred, labels=range(8), zero_division=0)
        np.testing.assert_allclose(metrics.precision, p)
        np.testing.assert_allclose(metrics.recall, r)
        np.testing.assert_allclose(metrics.f1, f)
        np.testing.assert_array_equal(metrics.support, s)
        assert metrics.macro_f1 == pytest.approx(f1_score(true, pred, average="macro", zero_division=0))
        assert metrics.accuracy == pytest.approx(np.mean(true == pred))
        np.testing.assert_array_equal(metrics.confusion, sk_confusion(true, pred, labels=range(8)))


def test_row_normalized_rows_sum_to_one_and_diagonal_is_recall():
    confusion = confusion_matrix([0, 0, 1, 1, 1, 2], [0, 1, 1, 1, 0, 2], 4)
    fractions = row_normalized(confusion)
    np.testing.assert_allclose(fractions.sum(axis=1), [1, 1, 1, 0])
    np.testing.assert_allclose(np.diag(fractions)[:3], frame_metrics([0, 0, 1, 1, 1, 2], [0, 1, 1, 1, 0, 2], 4).recall[:3])


def test_frame_metrics_refuse_mismatched_inputs():
    with pytest.raises(HaraInputError, match="must have one length"):
        frame_metrics([0, 1], [0], 2)
    with pytest.raises(HaraInputError, match=r"predicted label ids must lie in 0\.\.1"):
        frame_metrics([0, 1], [0, 2], 2)


def test_segments_and_levenshtein_match_the_reference():
    rng = np.random.default_rng(1)
    for _ in range(30):
        seq = _blocky(rng, int(rng.integers(1, 200)), 4)
        labels, starts, ends = segments_of(seq, background_id=0)
        ref = _ref_segments(list(seq), 0)
        assert labels.tolist() == ref[0] and starts.tolist() == ref[1] and ends.tolist() == ref[2]
        a, b = rng.integers(0, 4, int(rng.integers(0, 12))), rng.integers(0, 4, int(rng.integers(0, 12)))
        assert levenshtein(a, b) == _ref_levenshtein(list(a), list(b))


def test_edit_and_overlap_f1_match_the_reference():
    rng = np.random.default_rng(2)
    for _ in range(40):
        true = _blocky(rng, 300, 5)
        pred = true.copy()
        flips = rng.random(300) < rng.uniform(0, 0.2)
        pred[flips] = rng.integers(0, 5, flips.sum())
        pred = np.roll(pred, int(rng.integers(-5, 6)))
        p_labels, _, _ = _ref_segments(list(pred), 0)
        y_labels, _, _ = _ref_segments(list(true), 0)
        longest = max(len(p_labels), len(y_labels))
        expected_edit = 1.0 if longest == 0 else 1 - _ref_levenshtein(p_labels, y_labels) / longest
        assert edit_score(true, pred, background_id=0) == pytest.approx(expected_edit)
        for overlap in (0.1, 0.25, 0.5):
            assert overlap_counts(true, pred, overlap, background_id=0) == _ref_f_score(list(pred), list(true), overlap, 0)


def test_segment_metrics_of_perfect_and_flickering_predictions():
    true = np.repeat([0, 1, 2, 0, 3], 20)
    perfect = segment_metrics([true], [true], background_id=0)
    assert perfect.edit == 1.0 and all(v == 1.0 for v in perfect.f1_at.values())
    assert perfect.true_segments == 3
    flicker = true.copy()
    flicker[25::4] = 3  # spurious one-sample segments inside label 1..
    noisy = segment_metrics([true], [flicker], background_id=0)
    assert noisy.edit < 0.5
    assert noisy.f1_at[0.5] < 1.0
    # Two stretches: counts add up before F1 is taken.
    both = segment_metrics([true, true], [true, flicker], background_id=0)
    assert both.true_segments == 6
    assert both.edit == pytest.approx((1.0 + noisy.edit) / 2)


def test_segment_metrics_refuse_unequal_stretches():
    with pytest.raises(HaraInputError, match="1 true and 2 predicted stretches"):
        segment_metrics([[0, 1]], [[0, 1], [1]])
    with pytest.raises(HaraInputError, match="2 true and 1 predicted labels"):
        segment_metrics([[0, 1]], [[0]])


def test_labels_that_occur_nowhere_have_no_score_in_json():
    from hara.labels import LabelVocabulary

    data = frame_metrics([0, 1, 1], [0, 1, 2], 4).to_dict(LabelVocabulary(("a", "b", "c", "d"), "a"))
    assert data["per_class_f1"] == {"a": 1.0, "b": pytest.approx(2 / 3), "c": 0.0, "d": None}
    assert data["macro_f1"] == pytest.approx((1 + 2 / 3 + 0) / 3)
