"""``hgb``: histogram gradient-boosted trees on the 684 vector (a model the thesis did not try).

scikit-learn's ``HistGradientBoostingClassifier`` (unweighted by default), one tree per
class and iteration, multinomial loss. As for the SVMs only arrays are kept: every tree's
nodes (feature, threshold, where missing values go, children, leaf value), flattened into
one node table, plus the baseline; prediction walks all trees at once with NumPy
(:func:`tree_raw_predictions`), so a model file holds no code. Scores are class
probabilities (softmax of the summed leaf values).
"""

from __future__ import annotations

from typing import Any, ClassVar

import numpy as np
import numpy.typing as npt
from numpy.typing import NDArray

from hara.data.inputs import POSITIONS, RELATIONS, SVM684, InputKind, ModelInputs
from hara.errors import HaraInputError
from hara.features.svm import SvmFeatures
from hara.jit import compiled_or_reference
from hara.models import compiled
from hara.models.base import ModelState, ProgressCallback, Recognizer, register
from hara.models.container import require_arrays

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]

_NODE_ARRAYS = ("feature", "threshold", "missing_left", "left", "right", "is_leaf", "value")
_TREE_ARRAYS = ("roots", "tree_class", "baseline")
#: Samples walked together: bounds the (samples x trees) index arrays.
_BLOCK_SAMPLES = 2048
#: Steps every walk takes before the finished ones are dropped (see :meth:`TreeWalk._leaves`).
_STEPS_PER_ROUND = 3


class TreeWalk:
    """All trees of a model compiled for walking every (sample, tree) pair at once.

    Leaves point to themselves with an infinite threshold, so walks step on without checking
    which are done until the end of a round; a node's two children lie side by side in one
    table, so a step is a few gathers over the node indices of all walks (the NumPy
    reference, :meth:`_reference_call`); the compiled kernel walks the same table.
    """

    def __init__(self, nodes: dict[str, NDArray[Any]], roots: IntArray, tree_class: IntArray,
                 baseline: FloatArray) -> None:
        is_leaf = np.asarray(nodes["is_leaf"], dtype=bool)
        index = np.arange(is_leaf.size, dtype=np.intp)
        self.feature = np.where(is_leaf, 0, nodes["feature"]).astype(np.intp)
        self.threshold = np.where(is_leaf, np.inf, nodes["threshold"]).astype(np.float64)
        self.missing_left = np.asarray(nodes["missing_left"], dtype=bool) & ~is_leaf
        self.nan_right = (~self.missing_left).astype(np.intp)
        self.children = np.stack([np.where(is_leaf, index, nodes["left"]),
                                  np.where(is_leaf, index, nodes["right"])], axis=1).astype(np.intp).reshape(-1)
        self.leaf_value = np.asarray(nodes["value"], dtype=np.float64)
        self.is_leaf = is_leaf
        self.roots = np.asarray(roots, dtype=np.intp)
        self.tree_class = np.asarray(tree_class, dtype=np.intp)
        self.baseline = np.asarray(baseline, dtype=np.float64)
        # Sum tree outputs class by class: a (trees, classes) one-hot matrix.
        self.membership = np.zeros((self.roots.size, self.baseline.size))
        self.membership[np.arange(self.roots.size), tree_class] = 1.0
        self.tree_depth = _tree_depths(self.children, is_leaf, self.roots)

    def __call__(self, x: npt.ArrayLike) -> FloatArray:
        """Summed leaf values per class of samples ``x`` (S, D), shape (S, K).

        The compiled walk (:func:`hara.models.compiled.tree_raw_scores`), or
        :meth:`_reference_call` where kernels are off: the same leaves, their sums to 1e-12
        relative (the reference's matrix product adds them in BLAS's order).
        """
        values = np.asarray(x, dtype=np.float64)
        return compiled_or_reference("tree_raw_scores", lambda: self._compiled_call(values),
                                     lambda: self._reference_call(values))

    def _compiled_call(self, values: FloatArray) -> FloatArray:
        out: FloatArray = compiled.tree_raw_scores(
            np.ascontiguousarray(values), self.feature, self.threshold, self.nan_right, self.children,
            self.leaf_value, self.roots, self.tree_class, self.tree_depth, self.baseline)
        return out

    def _reference_call(self, values: FloatArray) -> FloatArray:
        """The NumPy walk of all (sample, tree) pairs at once: the definition the kernel is tested against."""
        out = np.empty((values.shape[0], self.baseline.size))
        for start in range(0, values.shape[0], _BLOCK_SAMPLES):
            block = np.ascontiguousarray(values[start:start + _BLOCK_SAMPLES])
            out[start:start + block.shape[0]] = self.leaf_value[self._leaves(block)] @ self.membership
        out += self.baseline
        return out

    def _leaves(self, block: FloatArray) -> NDArray[np.intp]:
        """The leaf each (sample, tree) walk ends at, shape (S, T).

        Walks take :data:`_STEPS_PER_ROUND` steps at a time; after each round the walks that
        reached their leaf leave the arrays, so the work follows the mean depth (about 5 on
        the demo's trees), not the deepest tree's (over 20).
        """
        flat = block.reshape(-1)
        trees = self.roots.size
        node = np.tile(self.roots, block.shape[0])
        offset = np.repeat(np.arange(block.shape[0], dtype=np.intp) * block.shape[1], trees)
        where = np.arange(node.size, dtype=np.intp)
        leaves = np.empty(node.size, dtype=np.intp)
        missing = bool(np.isnan(flat).any())
        while node.size:
            for _ in range(_STEPS_PER_ROUND):
                x_value = flat[offset + self.feature[node]]
                go_right = ~(x_value <= self.threshold[node])  # NaN goes right unless the node sends it left
                if missing:
                    go_right &= ~(np.isnan(x_value) & self.missing_left[node])
                node = self.children[2 * node + go_right]
            done = self.is_leaf[node]
            leaves[where[done]] = node[done]
            walking = ~done
            node, offset, where = node[walking], offset[walking], where[walking]
        return leaves.reshape(block.shape[0], trees)


def _tree_depths(children: NDArray[np.intp], is_leaf: NDArray[np.bool_], roots: NDArray[np.intp]) -> NDArray[np.intp]:
    """Each tree's deepest leaf in steps from its root, shape (T,), walking all trees level by level."""
    depth = np.zeros(roots.size, dtype=np.intp)
    frontier, tree = roots, np.arange(roots.size, dtype=np.intp)
    level = 0
    while frontier.size:
        depth[tree] = level  # a tree's frontier is non-empty down to its deepest level
        inner = ~is_leaf[frontier]
        frontier = np.concatenate([children[2 * frontier[inner]], children[2 * frontier[inner] + 1]])
        tree = np.tile(tree[inner], 2)
        level += 1
    return depth


def tree_raw_predictions(
    x: npt.ArrayLike, nodes: dict[str, NDArray[Any]], roots: IntArray, tree_class: IntArray, baseline: FloatArray
) -> FloatArray:
    """Summed leaf values per class, shape (S, K): baseline plus each class's trees.

    A sample goes left where its feature value is ``<=`` the node's threshold, and where it
    is NaN when the node says so; as scikit-learn's predictor for numeric features.
    """
    return TreeWalk(nodes, roots, tree_class, baseline)(x)


def _softmax(raw: FloatArray) -> FloatArray:
    shifted = np.exp(raw - raw.max(axis=1, keepdims=True))
    return shifted / shifted.sum(axis=1, keepdims=True)


@register("hgb")
class HgbRecognizer(Recognizer):
    """Gradient-boosted trees (``HistGradientBoostingClassifier``) on the 684 vector.

    Parameters
    ----------
    max_iter : int
        Boosting iterations (trees per class), default 100.
    learning_rate : float
        Shrinkage, default 0.1.
    max_leaf_nodes : int
        Leaves per tree, default 31.
    min_samples_leaf : int
        Default 20.
    l2_regularization : float
        Default 0.
    max_features : float
        Fraction of features each split considers (default 0.5: faster, a little more varied).
    class_weight : {None, "balanced"}
        None by default: with any sample weights, scikit-learn 1.9 bins every feature with
        weighted percentiles, which takes minutes on the 684 columns; the trees cope with the
        label imbalance well enough unweighted (see the demo's per-class F1).
    random_state : int
        Seeds the feature subsampling.
    threads : int or None
        OpenMP threads while training (None: all cores). Default 1: the trees' many short
        parallel steps make threads wait for each other, and on a machine that other work
        keeps busy two threads were 7 times slower than one (2,821 samples, 20 iterations:
        8 s against 59 s); on an idle machine more threads help somewhat.
    """

    input_kind: ClassVar[InputKind] = SVM684
    score_kind = "probability"

    def __init__(self, *, max_iter: int = 100, learning_rate: float = 0.1, max_leaf_nodes: int = 31,
                 min_samples_leaf: int = 20, l2_regularization: float = 0.0, max_features: float = 0.5,
                 class_weight: str | None = None, random_state: int = 0, threads: int | None = 1) -> None:
        self.max_iter = max_iter
        self.learning_rate = learning_rate
        self.max_leaf_nodes = max_leaf_nodes
        self.min_samples_leaf = min_samples_leaf
        self.l2_regularization = l2_regularization
        self.max_features = max_features
        self.class_weight = class_weight
        self.random_state = random_state
        self.threads = threads

    def _check_params(self) -> None:
        for name, low in (("max_iter", 1), ("max_leaf_nodes", 2), ("min_samples_leaf", 1)):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int) or value < low:
                raise HaraInputError(f"The parameter {name} of 'hgb' must be a whole number >= {low}. "
                                     f"Got {value!r} instead.")
        if not (isinstance(self.learning_rate, (int, float)) and 0 < self.learning_rate <= 1):
            raise HaraInputError(f"The parameter learning_rate of 'hgb' must lie in (0, 1]. "
                                 f"Got {self.learning_rate!r} instead.")
        if not (isinstance(self.max_features, (int, float)) and 0 < self.max_features <= 1):
            raise HaraInputError(f"The parameter max_features of 'hgb' must lie in (0, 1]. "
                                 f"Got {self.max_features!r} instead.")
        if not (isinstance(self.l2_regularization, (int, float)) and self.l2_regularization >= 0):
            raise HaraInputError(f"The parameter l2_regularization of 'hgb' must be >= 0. "
                                 f"Got {self.l2_regularization!r} instead.")
        if self.threads is not None and (isinstance(self.threads, bool) or not isinstance(self.threads, int)
                                         or self.threads < 1):
            raise HaraInputError(f"The parameter threads of 'hgb' must be a whole number >= 1 or None. "
                                 f"Got {self.threads!r} instead.")
        if self.class_weight not in ("balanced", None):
            raise HaraInputError(f"The parameter class_weight of 'hgb' must be 'balanced' or None. "
                                 f"Got {self.class_weight!r} instead.")

    def _fit(self, inputs: ModelInputs, label_ids: IntArray, *, validation: Any, progress: ProgressCallback | None) -> None:
        from sklearn.ensemble import HistGradientBoostingClassifier
        from threadpoolctl import threadpool_limits

        assert isinstance(inputs, SvmFeatures)
        if progress is not None:
            progress(0, 1)
        with threadpool_limits(self.threads, user_api="openmp"):
            estimator = HistGradientBoostingClassifier(
                max_iter=self.max_iter, learning_rate=self.learning_rate, max_leaf_nodes=self.max_leaf_nodes,
                min_samples_leaf=self.min_samples_leaf, l2_regularization=self.l2_regularization,
                max_features=self.max_features, class_weight=self.class_weight, early_stopping=False,
                random_state=self.random_state,
            ).fit(inputs.as_float32().values, label_ids)
        self._restore(_tree_arrays(estimator), source=self.name)
        if progress is not None:
            progress(1, 1)

    def _restore(self, arrays: dict[str, NDArray[Any]], *, source: str) -> None:
        require_arrays(arrays, _NODE_ARRAYS + _TREE_ARRAYS, source=source)
        nodes = {name: np.asarray(arrays[name]).reshape(-1) for name in _NODE_ARRAYS}
        count = nodes["feature"].size
        if any(nodes[name].size != count for name in _NODE_ARRAYS):
            raise HaraInputError(f"{source}: the tree node arrays differ in length.")
        nodes["feature"] = nodes["feature"].astype(np.int64)
        nodes["left"], nodes["right"] = nodes["left"].astype(np.int64), nodes["right"].astype(np.int64)
        nodes["is_leaf"], nodes["missing_left"] = nodes["is_leaf"].astype(bool), nodes["missing_left"].astype(bool)
        nodes["threshold"], nodes["value"] = nodes["threshold"].astype(np.float64), nodes["value"].astype(np.float64)
        roots = np.asarray(arrays["roots"]).reshape(-1).astype(np.int64)
        tree_class = np.asarray(arrays["tree_class"]).reshape(-1).astype(np.int64)
        baseline = np.asarray(arrays["baseline"], dtype=np.float64).reshape(-1)
        classes = self.classes_.size
        features = len(self.input_spec_.schema) if self.input_spec_.schema is not None else 0
        inner = ~nodes["is_leaf"]
        index = np.arange(count)
        if baseline.size != classes or tree_class.size != roots.size or np.any((tree_class < 0) | (tree_class >= classes)):
            raise HaraInputError(f"{source}: the trees do not fit the model's {classes} classes.")
        if np.any((roots < 0) | (roots >= count)):
            raise HaraInputError(f"{source}: a tree root lies outside the {count} nodes.")
        # Children always come after their parent, so every walk ends at a leaf.
        if np.any(inner & ((nodes["left"] <= index) | (nodes["right"] <= index)
                           | (nodes["left"] >= count) | (nodes["right"] >= count))):
            raise HaraInputError(f"{source}: the tree nodes link outside their tree or backwards.")
        if np.any(inner & ((nodes["feature"] < 0) | (nodes["feature"] >= features))):
            raise HaraInputError(f"{source}: a tree splits on a feature outside the model's {features}.")
        if not (np.all(np.isfinite(nodes["value"])) and np.all(np.isfinite(baseline))
                and not np.any(np.isnan(nodes["threshold"][inner]))):
            raise HaraInputError(f"{source}: the trees hold NaN or infinite values.")
        self._nodes, self._roots, self._tree_class, self._baseline = nodes, roots, tree_class, baseline
        self._walk = TreeWalk(nodes, roots, tree_class, baseline)
        self.n_trees_ = int(roots.size)

    def _scores(self, inputs: ModelInputs) -> FloatArray:
        assert isinstance(inputs, SvmFeatures)
        raw = self._walk(inputs.as_float32().values)
        if self.classes_.size == 2:  # one tree per iteration: the log-odds of the second class
            positive = 1.0 / (1.0 + np.exp(-raw[:, 1]))
            return np.stack([1.0 - positive, positive], axis=1)
        return _softmax(raw)

    def _get_state(self) -> ModelState:
        arrays: dict[str, NDArray[Any]] = {name: self._nodes[name] for name in _NODE_ARRAYS}
        arrays.update(roots=self._roots, tree_class=self._tree_class, baseline=self._baseline)
        return ModelState(config={"n_trees": self.n_trees_}, arrays=arrays)

    def _set_state(self, state: ModelState, *, source: str) -> None:
        self._check_params()
        self._restore(state.arrays, source=source)


def _tree_arrays(estimator: Any) -> dict[str, NDArray[Any]]:
    """One node table for all trees of a fitted HistGradientBoostingClassifier."""
    parts: dict[str, list[NDArray[Any]]] = {name: [] for name in _NODE_ARRAYS}
    roots, tree_class = [], []
    offset = 0
    binary = estimator.n_trees_per_iteration_ == 1
    for iteration in estimator._predictors:
        for k, predictor in enumerate(iteration):
            nodes = predictor.nodes
            if np.any(nodes["is_categorical"]):
                raise AssertionError("categorical splits are not used for the SVM vector")
            roots.append(offset)
            tree_class.append(1 if binary else k)
            parts["feature"].append(nodes["feature_idx"].astype(np.int32))
            parts["threshold"].append(nodes["num_threshold"].astype(np.float64))
            parts["missing_left"].append(nodes["missing_go_to_left"].astype(bool))
            parts["left"].append(nodes["left"].astype(np.int64) + offset)
            parts["right"].append(nodes["right"].astype(np.int64) + offset)
            parts["is_leaf"].append(nodes["is_leaf"].astype(bool))
            parts["value"].append(nodes["value"].astype(np.float64))
            offset += nodes.size
    arrays: dict[str, NDArray[Any]] = {name: np.concatenate(chunks) for name, chunks in parts.items()}
    baseline = np.asarray(estimator._baseline_prediction, dtype=np.float64).reshape(-1)
    # Binary: one raw value (the second class's log-odds), kept in column 1 of two.
    arrays["baseline"] = np.array([0.0, baseline[0]]) if binary else baseline
    arrays["roots"] = np.array(roots, dtype=np.int64)
    arrays["tree_class"] = np.array(tree_class, dtype=np.int64)
    return arrays


@register("hgb_relations")
class HgbRelationsRecognizer(HgbRecognizer):
    """``hgb`` on the ``relations`` vector: every hand-object and object-object relation of the
    scene and its changes (:mod:`hara.features.relations`), for scenes the 684 vector's slots
    fit badly (few objects, no gaze). Same parameters as ``hgb``."""

    input_kind = RELATIONS


@register("baseline")
class BaselineRecognizer(HgbRecognizer):
    """The plain baseline: ``hgb`` on hand and object positions and their 0.25 s velocities
    (the ``positions`` vector), to show how far the other models' features are ahead of it."""

    input_kind = POSITIONS
