"""Label statistics of simulated sessions follow thesis Table 3.2."""

import numpy as np
import pytest

from hara.sim import simulate
from hara.sim.checks import THESIS_TABLE_3_2, label_statistics


@pytest.fixture(scope="module")
def statistics():
    recordings = list(simulate(minutes=20.0, sessions=2, seed=1))
    return label_statistics(r.labels for r in recordings)


@pytest.mark.parametrize("label", list(THESIS_TABLE_3_2))
def test_time_share_per_label_is_within_4_points(statistics, label: str) -> None:
    assert abs(statistics.time_share[label] - THESIS_TABLE_3_2[label][1]) <= 4.0


@pytest.mark.parametrize("label", list(THESIS_TABLE_3_2))
def test_mean_duration_per_label_is_within_30_percent(statistics, label: str) -> None:
    expected = THESIS_TABLE_3_2[label][2]
    assert abs(statistics.mean_duration_s[label] - expected) <= 0.3 * expected


@pytest.mark.parametrize("label", list(THESIS_TABLE_3_2))
def test_segment_share_per_label_is_within_4_points(statistics, label: str) -> None:
    assert abs(statistics.segment_share[label] - THESIS_TABLE_3_2[label][0]) <= 4.0


def test_reaching_comes_before_every_manipulation() -> None:
    (recording,) = simulate(minutes=5.0, sessions=1, seed=2)
    labels = recording.labels.labels
    for previous, label in zip(labels[:-1], labels[1:], strict=True):
        if label in ("pouring", "drinking", "opening", "closing", "scrubbing"):
            assert previous == "reaching"
        if label == "placing":
            assert previous in ("reaching", "pouring", "drinking", "scrubbing")
        if label == "reaching":
            assert previous in ("null", "placing", "opening", "closing")
    assert np.all(recording.labels.durations_s > 0.1)
