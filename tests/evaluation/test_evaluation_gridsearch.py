"""The fast (precomputed-kernel) grid search finds what the exhaustive one finds; learning curves."""

from __future__ import annotations

import numpy as np
import pytest

from hara.errors import HaraInputError
from hara.evaluation.gridsearch import grid_search, powers_of_two, rbf_from_distances
from hara.evaluation.learning import default_repeats, learning_curve
from hara.models.kernels import squared_distances

CS = powers_of_two([-1, 1, 3])
GAMMAS = powers_of_two([-11, -9, -7])


@pytest.fixture(scope="module")
def small_train(sim_split):
    rows = np.arange(0, len(sim_split.train), 2)  # every other sample: 700
    return sim_split.train.subset(rows)


def test_precomputed_and_exhaustive_search_agree(small_train):
    fast = grid_search(small_train, Cs=CS, gammas=GAMMAS, method="precomputed", n_jobs=2)
    exhaustive = grid_search(small_train, Cs=CS, gammas=GAMMAS, method="rbf", n_jobs=2)
    assert fast.fold_f1.shape == (3, 3, 2)
    np.testing.assert_allclose(fast.mean_f1, exhaustive.mean_f1, atol=0.01)
    assert fast.best == exhaustive.best
    table = fast.table()
    assert table.count("\n") == 4 and "**" in table
    data = fast.to_dict()
    assert data["best"]["C"] == fast.best[0] and len(data["mean_f1"]) == 3


def test_rbf_from_distances_in_threads():
    rng = np.random.default_rng(0)
    x = rng.normal(size=(50, 8)).astype(np.float32)
    distances = squared_distances(x, x)
    np.testing.assert_allclose(rbf_from_distances(distances, 0.1, n_jobs=2), np.exp(-0.1 * distances.astype(float)), rtol=1e-6)


def test_grid_search_refuses_bad_settings(small_train):
    with pytest.raises(HaraInputError, match="tunes C and gamma of the one-vs-one SVM .*; 'hgb' is not one"):
        grid_search(small_train, model="hgb", Cs=CS, gammas=GAMMAS)
    with pytest.raises(HaraInputError, match="Unknown grid search method 'random'"):
        grid_search(small_train, Cs=CS, gammas=GAMMAS, method="random")
    with pytest.raises(HaraInputError, match="at least one C and one gamma, all positive"):
        grid_search(small_train, Cs=(), gammas=GAMMAS)
    with pytest.raises(HaraInputError, match="whole number of folds >= 2"):
        grid_search(small_train, Cs=CS, gammas=GAMMAS, folds=1)


def test_grid_search_on_a_dask_cluster(small_train):
    distributed = pytest.importorskip("distributed")
    with distributed.LocalCluster(n_workers=1, threads_per_worker=2, processes=False, dashboard_address=None) as cluster:
        remote = grid_search(small_train, Cs=CS[:2], gammas=GAMMAS[:2], scheduler=cluster.scheduler_address)
    local = grid_search(small_train, Cs=CS[:2], gammas=GAMMAS[:2])
    assert remote.backend.startswith(("tcp://", "inproc://"))
    np.testing.assert_allclose(remote.mean_f1, local.mean_f1, atol=1e-9)


def test_unreachable_scheduler(small_train, monkeypatch):
    pytest.importorskip("distributed")
    monkeypatch.setattr("hara.evaluation.gridsearch.DASK_CONNECT_TIMEOUT_S", 1.0)
    with pytest.raises(HaraInputError, match="Cannot reach the Dask scheduler at tcp://127.0.0.1:9"):
        grid_search(small_train, Cs=CS[:1], gammas=GAMMAS[:1], scheduler="tcp://127.0.0.1:9")


def test_learning_curve(sim_split):
    curve = learning_curve(sim_split.train, sim_split.validation, fractions=(0.1, 0.5, 1.0), repeats=(3, 2, 1),
                           n_jobs=2)
    assert curve.sizes == (140, 700, 1400)
    assert [len(v) for v in curve.f1] == [3, 2, 1]
    assert all(0 <= f <= 1 for values in curve.f1 for f in values)
    assert curve.std_f1[-1] == 0.0
    assert curve.mean_f1[-1] > curve.mean_f1[0]  # more data helps
    assert default_repeats(0.05) == 15 and default_repeats(0.75) == 1
    with pytest.raises(HaraInputError, match=r"fractions must lie in \(0, 1\]"):
        learning_curve(sim_split.train, sim_split.validation, fractions=(0.0,))
    with pytest.raises(HaraInputError, match="one repeat count >= 1 per fraction"):
        learning_curve(sim_split.train, sim_split.validation, fractions=(0.5, 1.0), repeats=(1,))


def test_raised_kernels_are_kernels_of_the_larger_gamma():
    from hara.evaluation.gridsearch import raise_kernel

    rng = np.random.default_rng(1)
    x = rng.normal(size=(40, 6)).astype(np.float32)
    distances = squared_distances(x, x)
    kernel = rbf_from_distances(distances, 2.0**-9, n_jobs=2)
    raise_kernel(kernel, 2.0, n_jobs=2)
    np.testing.assert_allclose(kernel, rbf_from_distances(distances, 2.0**-8), rtol=1e-12)
    raise_kernel(kernel, 3.0)
    np.testing.assert_allclose(kernel, rbf_from_distances(distances, 3 * 2.0**-8), rtol=1e-12)
