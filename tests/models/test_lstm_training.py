"""The training loop, configurations, determinism, learning curves and weight bytes."""

from __future__ import annotations

import numpy as np
import pytest

torch = pytest.importorskip("torch", reason="the LSTM recognizers need torch")

from numpy.testing import assert_allclose, assert_array_equal  # noqa: E402

from hara.errors import HaraInputError  # noqa: E402
from hara.models.lstm import StackedLstmClassifier  # noqa: E402
from hara.models.torch_training import (  # noqa: E402
    IMPROVED_CONFIG,
    THESIS_CONFIG,
    History,
    LstmConfig,
    balanced_class_weights,
    fit_network,
    holdout_blocks,
    load_state_bytes,
    lstm_config,
    macro_f1_score,
    plot_learning_curves,
    seeded,
    state_to_bytes,
)
from hara.sim.sanity import least_squares_classes, sanity_trajectories  # noqa: E402


def test_thesis_configuration_is_the_thesis():
    assert (THESIS_CONFIG.optimizer, THESIS_CONFIG.learning_rate, THESIS_CONFIG.batch_size,
            THESIS_CONFIG.patience) == ("rmsprop", 1e-3, 512, 10)
    assert not (THESIS_CONFIG.class_weights or THESIS_CONFIG.normalize_inputs or THESIS_CONFIG.gradient_clip_norm)
    assert lstm_config("thesis") is THESIS_CONFIG and lstm_config("improved") is IMPROVED_CONFIG
    assert lstm_config(IMPROVED_CONFIG.to_dict()) == IMPROVED_CONFIG


@pytest.mark.parametrize(("given", "match"), [
    ("fancy", "Unknown LSTM configuration 'fancy'; the configurations are thesis, improved"),
    ({"optimiser": "adam"}, r"Unknown LSTM configuration keys \['optimiser'\]"),
    ({"optimizer": "sgd"}, "optimizer must be 'rmsprop' or 'adamw', not 'sgd'"),
    ({"batch_size": 0}, "batch_size must be a whole number >= 1, not 0"),
    ({"learning_rate": -1.0}, "learning_rate must be positive, not -1.0"),
    ({"stop_metric": "accuracy"}, "stop_metric must be 'loss' or 'macro_f1', not 'accuracy'"),
    ({"validation_fraction": 1.0}, "validation_fraction must lie between 0 and 1, not 1.0"),
    (3, "must be a name or a mapping. Got int instead"),
])
def test_bad_configurations_are_refused(given, match):
    with pytest.raises(HaraInputError, match=match):
        lstm_config(given)


def test_balanced_class_weights_follow_sklearn():
    labels = np.array([0, 0, 0, 1, 2, 2])
    assert_allclose(balanced_class_weights(labels, 4), [6 / 9, 6 / 3, 6 / 6, 0.0])


def test_holdout_blocks_are_contiguous_and_about_the_fraction():
    mask = holdout_blocks(1050, fraction=0.2, block=100, seed=3)
    assert mask.sum() in (200, 250)  # 2 of 11 blocks; the last block is short
    starts = np.flatnonzero(np.diff(mask.astype(int)) == 1) + 1
    assert all(start % 100 == 0 for start in starts)
    assert_array_equal(mask, holdout_blocks(1050, fraction=0.2, block=100, seed=3))
    small = holdout_blocks(50, fraction=0.2, block=100, seed=0)
    assert small.sum() == 10 and small[-10:].all()


def _sanity_tensors(count, seed):
    sequences, labels = sanity_trajectories(count, seed=seed, classes=4)
    return {"sequences": torch.from_numpy(sequences)}, torch.from_numpy(labels)


def _train(seed, *, config, epochs=4):
    train, train_labels = _sanity_tensors(1200, 1)
    val, val_labels = _sanity_tensors(300, 2)
    with seeded(seed, threads=1):
        network = StackedLstmClassifier(2, 4, hidden=16, layers=2)
        history = fit_network(network, train, train_labels, val, val_labels, config=config, classes=4,
                              device=torch.device("cpu"), progress=False)
    return network, history


def test_training_learns_and_keeps_the_best_epoch():
    config = LstmConfig(name="t", optimizer="adamw", learning_rate=1e-2, batch_size=64, max_epochs=6)
    network, history = _train(0, config=config)
    assert history.epochs == 6 and len(history.val_loss) == len(history.train_accuracy) == 6
    assert history.val_accuracy[history.best_epoch] > 0.8
    assert history.best_epoch == int(np.argmin(history.val_loss))
    assert history.train_loss[-1] < history.train_loss[0]
    val, labels = _sanity_tensors(300, 2)
    with torch.no_grad():
        accuracy = (network.eval()(val).argmax(1) == labels).float().mean()
    assert accuracy == pytest.approx(history.val_accuracy[history.best_epoch], abs=1e-6)


def test_macro_f1_score_matches_scikit_learn():
    from sklearn.metrics import f1_score

    rng = np.random.default_rng(4)
    truth = rng.integers(0, 5, 300)
    predicted = np.where(rng.random(300) < 0.6, truth, rng.integers(0, 6, 300))
    expected = f1_score(truth, predicted, average="macro")
    assert macro_f1_score(torch.from_numpy(truth), torch.from_numpy(predicted), 7) == pytest.approx(expected)
    assert macro_f1_score(torch.tensor([0, 0, 1]), torch.tensor([0, 1, 1]), 3) == pytest.approx((2 / 3 + 2 / 3) / 2)
    assert macro_f1_score(torch.zeros(0, dtype=torch.int64), torch.zeros(0, dtype=torch.int64), 3) == 0.0


def test_stopping_on_macro_f1_keeps_the_best_f1_epoch():
    config = LstmConfig(name="t", optimizer="adamw", learning_rate=1e-2, batch_size=64, max_epochs=5,
                        stop_metric="macro_f1")
    network, history = _train(0, config=config)
    assert len(history.val_macro_f1) == history.epochs == 5
    assert history.best_epoch == int(np.argmax(history.val_macro_f1))
    val, labels = _sanity_tensors(300, 2)
    with torch.no_grad():
        predicted = network.eval()(val).argmax(1)
    assert macro_f1_score(labels, predicted, 4) == pytest.approx(history.val_macro_f1[history.best_epoch], abs=1e-6)
    assert IMPROVED_CONFIG.stop_metric == "macro_f1" and THESIS_CONFIG.stop_metric == "loss"


def test_early_stopping_waits_patience_epochs():
    # A learning rate of ~0 never improves after the first epoch.
    config = LstmConfig(name="t", optimizer="adamw", learning_rate=1e-12, batch_size=256, max_epochs=50, patience=3)
    _, history = _train(0, config=config)
    assert history.stopped_early and history.epochs == history.best_epoch + 4


def test_training_is_deterministic_given_a_seed_and_restores_the_global_state():
    config = LstmConfig(name="t", batch_size=128, max_epochs=2)
    torch.manual_seed(123)
    before = torch.rand(1)
    torch.manual_seed(123)
    first, history = _train(7, config=config)
    after = torch.rand(1)
    assert after == before  # the caller's generator is untouched
    second, again = _train(7, config=config)
    other, _ = _train(8, config=config)
    for (name, a), b in zip(first.state_dict().items(), second.state_dict().values(), strict=True):
        assert torch.equal(a, b), name
    assert history.val_loss == again.val_loss
    assert not all(torch.equal(a, c) for a, c in zip(first.state_dict().values(), other.state_dict().values(),
                                                      strict=True))


def test_learning_curve_png(tmp_path):
    history = History(train_loss=[1.0, 0.5, 0.4], train_accuracy=[0.5, 0.7, 0.8], val_loss=[1.1, 0.7, 0.8],
                      val_accuracy=[0.4, 0.6, 0.6], best_epoch=1)
    path = plot_learning_curves(history, tmp_path / "curves.png", title="test")
    assert path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert History.from_dict(history.to_dict()) == history


def test_weights_round_trip_and_bad_bytes_are_refused():
    network = StackedLstmClassifier(2, 3, hidden=4, layers=1)
    copy = StackedLstmClassifier(2, 3, hidden=4, layers=1)
    load_state_bytes(copy, state_to_bytes(network))
    for a, b in zip(network.state_dict().values(), copy.state_dict().values(), strict=True):
        assert torch.equal(a, b)
    with pytest.raises(HaraInputError, match="net.bin: the network weights cannot be read"):
        load_state_bytes(copy, b"not a weights file", source="net.bin")
    with pytest.raises(HaraInputError, match="do not fit the network"):
        load_state_bytes(StackedLstmClassifier(2, 5, hidden=4, layers=1), state_to_bytes(network))


def test_weights_loading_never_unpickles_code(tmp_path):
    import io

    class Evil:
        def __reduce__(self):
            return (open, (str(tmp_path / "pwned"), "w"))

    buffer = io.BytesIO()
    torch.save({"lstm.weight": Evil()}, buffer)
    with pytest.raises(HaraInputError, match="cannot be read"):
        load_state_bytes(StackedLstmClassifier(2, 3, hidden=4, layers=1), buffer.getvalue())
    assert not (tmp_path / "pwned").exists()


def test_sanity_trajectories():
    sequences, labels = sanity_trajectories(4000, seed=0)
    assert sequences.shape == (4000, 11, 2) and sequences.dtype == np.float32
    assert set(np.unique(labels)) == set(range(8))
    assert np.abs(np.bincount(labels) - 500).max() < 100
    assert_array_equal(sequences[:, 0, 0].round(1), 0)  # one start point (plus noise)
    assert np.all(np.diff(sequences[:, :, 1].mean(axis=0)) > 0)  # forward in y
    again, _ = sanity_trajectories(4000, seed=0)
    assert_array_equal(sequences, again)
    with pytest.raises(HaraInputError, match="count must be a whole number >= 1. Got 0 instead"):
        sanity_trajectories(0, seed=0)


def test_least_squares_fit_of_the_sanity_shape():
    clean, labels = sanity_trajectories(2000, seed=3, noise_m=0.0)
    assert_array_equal(least_squares_classes(clean), labels)  # no noise: every class right
    noisy, labels = sanity_trajectories(20000, seed=3)
    accuracy = np.mean(least_squares_classes(noisy) == labels)
    # The fitted target errs by sigma = 0.01 / |shape| = 0.0127; a target at distance d from
    # one of the 7 inner borders crosses it with probability Phi(-d / sigma), which integrates
    # to sigma / sqrt(2 pi) per side; targets have density 1/2: 7 * 0.4 * sigma = 3.6 % wrong.
    assert 0.95 < accuracy < 0.975
    with pytest.raises(HaraInputError, match="22 steps have 11 points each"):
        least_squares_classes(noisy[:, :5])
