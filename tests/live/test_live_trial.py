"""The short live replay that ends `hara demo`: a session over 127.0.0.1, and its latency line."""

from __future__ import annotations

import math
import re

import pytest

from hara.errors import HaraInputError
from hara.live.trial import live_trial
from hara.models import load_model


def test_a_live_trial_publishes_at_the_sped_up_rate_and_says_its_latency(session, model_file):
    recording, path = session
    model = load_model(model_file)
    trial = live_trial(model, recording, speed=5.0, duration_s=2.0, session=path.name)
    # 2 s at 5 x real time: 10 s of session, 10 steps a second of it (computed or, when behind, skipped).
    assert trial.published + trial.skipped == pytest.approx(100, abs=6)
    assert trial.published >= 60 and trial.received == trial.published  # every message reached the subscriber
    assert trial.rate_hz == pytest.approx(trial.published / trial.elapsed_s) and 1.8 <= trial.elapsed_s <= 3.0
    assert 0 < trial.latency_ms["p50"] <= trial.latency_ms["p99"] <= trial.latency_ms["max"]
    assert re.match(r"tcp://127\.0\.0\.1:\d+$", trial.address)
    line = trial.line()
    assert line.startswith(f"live replay of {path.name} at 5x through {trial.address} (hgb): {trial.published} ")
    assert f"p50 {trial.latency_ms['p50']:.1f} ms, p99 {trial.latency_ms['p99']:.1f} ms" in line
    assert not math.isnan(trial.latency_ms["p99"])


def test_a_live_trial_refuses_what_it_cannot_play(session, model_file):
    recording, _ = session
    model = load_model(model_file)
    with pytest.raises(HaraInputError, match="positive speed and duration. Got speed 0"):
        live_trial(model, recording, speed=0.0)
    with pytest.raises(HaraInputError, match="at least 2 frames. Got 1"):
        live_trial(model, recording.window(0.0, 0.005))
