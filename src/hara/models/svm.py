"""The SVM recognizers of thesis 4.1: ``svm``, ``svm_nogaze``, ``svm_ovr``, ``svm_proba``.

All four are RBF SVCs with balanced class weights, C = 2^3 and gamma = 2^-8 by default
(the thesis's grid optimum), trained with scikit-learn's libsvm (``solver="libsvm"``) or,
when installed, the oneDAL solver of scikit-learn-intelex (``solver="sklearnex"``), which
solves the same problem several times faster. Only arrays are kept from the fitted
estimator: support vectors, coefficients, intercepts (and calibration sigmoids); scores
are computed from them with BLAS (:mod:`hara.models.kernels`), so prediction neither
needs nor runs libsvm and a model file holds no code.

* ``svm`` — one-vs-one SVC; scores in one-vs-rest shape as scikit-learn's
  ``decision_function_shape="ovr"`` (votes plus a confidence in (-1/3, 1/3)); the
  predicted label is the arg-max, so ties in votes go to the more confident class.
* ``svm_nogaze`` — the same on the 432 vector without gaze.
* ``svm_ovr`` — one binary SVC per class against the rest (``OneVsRestClassifier``);
  scores are their decision values.
* ``svm_proba`` — probabilities by per-class sigmoid (Platt) calibration of the ``svm``
  scores: ``CalibratedClassifierCV(SVC(...), method="sigmoid", ensemble=False)``, the
  route scikit-learn 1.9 names in deprecating ``SVC(probability=True)`` (removed in 1.11).
  The sigmoids are fitted on cross-validated scores (``calibration_folds``), then one SVC
  is fitted on all data; probabilities are the sigmoids normalized to sum to 1. Unlike
  libsvm's Platt scaling with pairwise coupling, this is not changed by scikit-learn's
  removal, and it keeps the arg-max close to the uncalibrated model's.
"""

from __future__ import annotations

import warnings
from typing import Any

import numpy as np
from numpy.typing import NDArray

from hara.data.inputs import SVM432, SVM684, ModelInputs
from hara.errors import HaraInputError
from hara.features.svm import SvmFeatures
from hara.models.base import ModelState, ProgressCallback, Recognizer, register
from hara.models.container import require_arrays
from hara.models.kernels import KernelExpansion, ovo_pair_weights, ovr_shape

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]

#: The thesis's grid optimum (thesis 6.2).
DEFAULT_C = 2.0**3
DEFAULT_GAMMA = 2.0**-8
SOLVERS: tuple[str, ...] = ("libsvm", "sklearnex")


def svc_class(solver: str) -> Any:
    """The SVC class of a solver: scikit-learn's, or scikit-learn-intelex's drop-in replacement.

    Raises
    ------
    HaraInputError
        For an unknown solver, or ``sklearnex`` when scikit-learn-intelex is not installed.
    """
    if solver == "libsvm":
        from sklearn.svm import SVC

        return SVC
    if solver == "sklearnex":
        try:
            from sklearnex.svm import SVC as IntelSVC
        except ImportError as exc:
            raise HaraInputError("The solver 'sklearnex' needs scikit-learn-intelex: "
                                 f"pip install scikit-learn-intelex ({exc}).") from None
        return IntelSVC
    raise HaraInputError(f"Unknown SVM solver {solver!r}; the solvers are {', '.join(SOLVERS)}.")


def make_svc(*, C: float, gamma: float, class_weight: str | None, tol: float, cache_size_mb: float,
             max_iter: int, solver: str) -> Any:
    """An unfitted RBF SVC (one-vs-one inside) with the given settings."""
    return svc_class(solver)(kernel="rbf", C=C, gamma=gamma, class_weight=class_weight, tol=tol,
                             cache_size=cache_size_mb, max_iter=max_iter, decision_function_shape="ovr")


def _fit_quietly(estimator: Any, x: NDArray[Any], y: IntArray) -> Any:
    from sklearn.exceptions import ConvergenceWarning

    with warnings.catch_warnings():
        # max_iter is the user's choice; convergence is reported through the fit result.
        warnings.simplefilter("ignore", ConvergenceWarning)
        return estimator.fit(x, y)


def ovo_arrays(svc: Any) -> dict[str, NDArray[Any]]:
    """The arrays that define a fitted multi-class SVC's one-vs-one decision values."""
    # The private _dual_coef_/_intercept_ keep libsvm's signs; the public ones are flipped for 2 classes.
    return {
        "support_vectors": np.asarray(svc.support_vectors_, dtype=np.float32),
        "dual_coef": np.asarray(svc._dual_coef_, dtype=np.float64),
        "intercept": np.asarray(svc._intercept_, dtype=np.float64),
        "n_support": np.asarray(svc._n_support, dtype=np.int64),
    }


class _OvoScores:
    """OvR-shaped scores of a one-vs-one SVC from its arrays (see :func:`ovo_arrays`)."""

    def __init__(self, arrays: dict[str, NDArray[Any]], gamma: float, *, classes: int, features: int, source: str):
        require_arrays(arrays, ("support_vectors", "dual_coef", "intercept", "n_support"), source=source)
        vectors, coef = arrays["support_vectors"], arrays["dual_coef"]
        intercept, counts = arrays["intercept"].reshape(-1), arrays["n_support"].reshape(-1)
        pairs = classes * (classes - 1) // 2
        if counts.size != classes or np.any(counts < 0) or vectors.ndim != 2 or vectors.shape[0] != counts.sum():
            raise HaraInputError(f"{source}: the support vectors ({vectors.shape}) do not fit the support counts "
                                 f"{counts.tolist()} of {classes} classes.")
        if vectors.shape[1] != features:
            raise HaraInputError(f"{source}: the support vectors have {vectors.shape[1]} features; the model's "
                                 f"inputs have {features}.")
        if coef.shape != (classes - 1, vectors.shape[0]) or intercept.size != pairs:
            raise HaraInputError(f"{source}: the coefficients {coef.shape} and intercepts ({intercept.size}) do not "
                                 f"fit {vectors.shape[0]} support vectors of {classes} classes.")
        if not (np.all(np.isfinite(vectors)) and np.all(np.isfinite(coef)) and np.all(np.isfinite(intercept))):
            raise HaraInputError(f"{source}: the SVM's arrays hold NaN or infinite values.")
        weights, self.first, self.second = ovo_pair_weights(coef, counts)
        # libsvm: decision = sum coef * K - rho, and scikit-learn's _intercept_ is -rho.
        self.expansion = KernelExpansion(vectors, weights, intercept, gamma)
        self.classes = classes

    def pair_decisions(self, values: NDArray[np.float32]) -> FloatArray:
        return self.expansion(values)

    def __call__(self, values: NDArray[np.float32]) -> FloatArray:
        return ovr_shape(self.pair_decisions(values), self.first, self.second, self.classes)


class _SvmBase(Recognizer):
    """Parameters and checks shared by the SVM recognizers."""

    input_kind = SVM684

    def __init__(self, *, C: float = DEFAULT_C, gamma: float = DEFAULT_GAMMA, class_weight: str | None = "balanced",
                 tol: float = 1e-3, cache_size_mb: float = 1000.0, max_iter: int = -1, solver: str = "libsvm",
                 n_jobs: int | None = None) -> None:
        self.C = C
        self.gamma = gamma
        self.class_weight = class_weight
        self.tol = tol
        self.cache_size_mb = cache_size_mb
        self.max_iter = max_iter
        self.solver = solver
        self.n_jobs = n_jobs

    def _check_params(self) -> None:
        self._check_stored_params()
        svc_class(self.solver)  # fitting needs the solver installed

    def _check_stored_params(self) -> None:
        """The checks that a model file's parameters pass; loading needs no solver (scores come from arrays)."""
        for name in ("C", "gamma", "tol", "cache_size_mb"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, (int, float)) or not np.isfinite(value) or value <= 0:
                raise HaraInputError(f"The SVM parameter {name} must be a positive number. Got {value!r} instead.")
        if self.class_weight not in ("balanced", None):
            raise HaraInputError(f"The SVM parameter class_weight must be 'balanced' or None. "
                                 f"Got {self.class_weight!r} instead.")
        if isinstance(self.max_iter, bool) or not isinstance(self.max_iter, int):
            raise HaraInputError(f"The SVM parameter max_iter must be a whole number (-1: no limit). "
                                 f"Got {self.max_iter!r} instead.")
        if self.solver not in SOLVERS:
            raise HaraInputError(f"Unknown SVM solver {self.solver!r}; the solvers are {', '.join(SOLVERS)}.")

    def _svc(self) -> Any:
        return make_svc(C=float(self.C), gamma=float(self.gamma), class_weight=self.class_weight, tol=float(self.tol),
                        cache_size_mb=float(self.cache_size_mb), max_iter=self.max_iter, solver=self.solver)

    @staticmethod
    def _values(inputs: ModelInputs) -> NDArray[np.float32]:
        assert isinstance(inputs, SvmFeatures)
        return inputs.as_float32().values

    @property
    def _features(self) -> int:
        assert self.input_spec_.schema is not None
        return len(self.input_spec_.schema)


@register("svm")
class SvmRecognizer(_SvmBase):
    """RBF SVC, one-vs-one inside, scores in one-vs-rest shape (the thesis's ``SVM``).

    Parameters
    ----------
    C : float
        Penalty of the error term (default 2^3); with balanced class weights, each class's
        C is scaled inversely to its sample count.
    gamma : float
        RBF kernel coefficient, 1/feature units squared (default 2^-8).
    class_weight : {"balanced", None}
    tol : float
        Stopping tolerance of the solver.
    cache_size_mb : float
        Kernel cache of the solver, MB (a large cache speeds up training).
    max_iter : int
        Solver iteration limit, -1 for none.
    solver : {"libsvm", "sklearnex"}
        scikit-learn's libsvm, or scikit-learn-intelex's oneDAL solver (when installed); only fitting
        needs the solver, a saved model loads and predicts without it.
    n_jobs : int, optional
        Parallel fits, for the models that fit several SVCs.
    """

    def _fit(self, inputs: ModelInputs, label_ids: IntArray, *, validation: Any, progress: ProgressCallback | None) -> None:
        if progress is not None:
            progress(0, 1)
        svc = _fit_quietly(self._svc(), self._values(inputs), label_ids)
        self.support_count_ = int(svc.support_vectors_.shape[0])
        self._arrays = ovo_arrays(svc)
        self._engine = _OvoScores(self._arrays, float(self.gamma), classes=self.classes_.size,
                                  features=self._features, source=self.name)
        if progress is not None:
            progress(1, 1)

    def _scores(self, inputs: ModelInputs) -> FloatArray:
        return self._engine(self._values(inputs))

    def _get_state(self) -> ModelState:
        return ModelState(config={"support_count": self.support_count_}, arrays=dict(self._arrays))

    def _set_state(self, state: ModelState, *, source: str) -> None:
        self._check_stored_params()
        self._arrays = {k: state.arrays[k] for k in ("support_vectors", "dual_coef", "intercept", "n_support")
                        if k in state.arrays}
        self._engine = _OvoScores(state.arrays, float(self.gamma), classes=self.classes_.size,
                                  features=self._features, source=source)
        self.support_count_ = int(self._arrays["support_vectors"].shape[0])


@register("svm_nogaze")
class SvmNoGazeRecognizer(SvmRecognizer):
    """``svm`` on the 432 vector without gaze (the thesis's ``SVM without gaze``)."""

    input_kind = SVM432


@register("svm_ovr")
class SvmOvrRecognizer(_SvmBase):
    """One binary RBF SVC per class against the rest (the thesis's ``SVM OvR``); same parameters as ``svm``.

    Scores are the binary decision values (positive: the class rather than the rest).
    """

    def _fit(self, inputs: ModelInputs, label_ids: IntArray, *, validation: Any, progress: ProgressCallback | None) -> None:
        from sklearn.multiclass import OneVsRestClassifier

        values = self._values(inputs)
        if progress is not None:
            progress(0, 1)
        wrapper = _fit_quietly(OneVsRestClassifier(self._svc(), n_jobs=self.n_jobs), values, label_ids)
        # One set of vectors for all classes: the union of the binary SVCs' support vectors.
        union = np.unique(np.concatenate([est.support_ for est in wrapper.estimators_]))
        position = np.full(values.shape[0], -1, dtype=np.int64)
        position[union] = np.arange(union.size)
        weights = np.zeros((union.size, len(wrapper.estimators_)))
        intercepts = np.zeros(len(wrapper.estimators_))
        for k, est in enumerate(wrapper.estimators_):
            weights[position[est.support_], k] = est.dual_coef_[0]  # public signs: positive = class k
            intercepts[k] = est.intercept_[0]
        self._arrays = {"support_vectors": values[union].astype(np.float32), "weights": weights,
                        "intercepts": intercepts}
        self._restore(self._arrays, source=self.name)
        if progress is not None:
            progress(1, 1)

    def _restore(self, arrays: dict[str, NDArray[Any]], *, source: str) -> None:
        require_arrays(arrays, ("support_vectors", "weights", "intercepts"), source=source)
        vectors, weights, intercepts = arrays["support_vectors"], arrays["weights"], arrays["intercepts"].reshape(-1)
        classes = self.classes_.size
        if vectors.ndim != 2 or vectors.shape[1] != self._features:
            raise HaraInputError(f"{source}: the support vectors {vectors.shape} do not have the model's "
                                 f"{self._features} features.")
        if weights.shape != (vectors.shape[0], classes) or intercepts.size != classes:
            raise HaraInputError(f"{source}: the weights {weights.shape} and intercepts ({intercepts.size}) do not "
                                 f"fit {vectors.shape[0]} support vectors and {classes} classes.")
        if not (np.all(np.isfinite(vectors)) and np.all(np.isfinite(weights)) and np.all(np.isfinite(intercepts))):
            raise HaraInputError(f"{source}: the SVM's arrays hold NaN or infinite values.")
        self._arrays = {"support_vectors": vectors, "weights": weights, "intercepts": intercepts}
        self._engine = KernelExpansion(vectors, weights, intercepts, float(self.gamma))
        self.support_count_ = int(vectors.shape[0])

    def _scores(self, inputs: ModelInputs) -> FloatArray:
        return self._engine(self._values(inputs))

    def _get_state(self) -> ModelState:
        return ModelState(config={"support_count": self.support_count_}, arrays=dict(self._arrays))

    def _set_state(self, state: ModelState, *, source: str) -> None:
        self._check_stored_params()
        self._restore(state.arrays, source=source)


@register("svm_proba")
class SvmProbaRecognizer(SvmRecognizer):
    """``svm`` with per-class sigmoid (Platt) calibration: scores are probabilities.

    Parameters
    ----------
    calibration_folds : int
        Folds of the cross-validation that gives the scores the sigmoids are fitted on
        (default 5, as libsvm's internal Platt scaling).
    **svm_params
        As ``svm``; ``n_jobs`` fits the folds in parallel.
    """

    score_kind = "probability"

    def __init__(self, *, C: float = DEFAULT_C, gamma: float = DEFAULT_GAMMA, class_weight: str | None = "balanced",
                 tol: float = 1e-3, cache_size_mb: float = 1000.0, max_iter: int = -1, solver: str = "libsvm",
                 n_jobs: int | None = None, calibration_folds: int = 5) -> None:
        super().__init__(C=C, gamma=gamma, class_weight=class_weight, tol=tol, cache_size_mb=cache_size_mb,
                         max_iter=max_iter, solver=solver, n_jobs=n_jobs)
        self.calibration_folds = calibration_folds

    def _check_stored_params(self) -> None:
        super()._check_stored_params()
        folds = self.calibration_folds
        if isinstance(folds, bool) or not isinstance(folds, int) or folds < 2:
            raise HaraInputError(f"The parameter calibration_folds must be a whole number >= 2. Got {folds!r} instead.")

    def _fit(self, inputs: ModelInputs, label_ids: IntArray, *, validation: Any, progress: ProgressCallback | None) -> None:
        from sklearn.calibration import CalibratedClassifierCV

        counts = np.bincount(label_ids)
        smallest = int(counts[counts > 0].min())
        if smallest < self.calibration_folds:
            raise HaraInputError(f"Calibration with {self.calibration_folds} folds needs at least that many samples "
                                 f"of every label; the rarest label has {smallest}.")
        if progress is not None:
            progress(0, 1)
        calibrated = CalibratedClassifierCV(self._svc(), method="sigmoid", ensemble=False,
                                            cv=self.calibration_folds, n_jobs=self.n_jobs)
        calibrated = _fit_quietly(calibrated, self._values(inputs), label_ids)
        part = calibrated.calibrated_classifiers_[0]
        svc = part.estimator
        self.support_count_ = int(svc.support_vectors_.shape[0])
        self._arrays = ovo_arrays(svc)
        self._arrays["sigmoid_a"] = np.array([c.a_ for c in part.calibrators], dtype=np.float64).reshape(-1)
        self._arrays["sigmoid_b"] = np.array([c.b_ for c in part.calibrators], dtype=np.float64).reshape(-1)
        self._restore(self._arrays, source=self.name)
        if progress is not None:
            progress(1, 1)

    def _restore(self, arrays: dict[str, NDArray[Any]], *, source: str) -> None:
        require_arrays(arrays, ("sigmoid_a", "sigmoid_b"), source=source)
        self._engine = _OvoScores(arrays, float(self.gamma), classes=self.classes_.size, features=self._features,
                                  source=source)
        a, b = arrays["sigmoid_a"].reshape(-1), arrays["sigmoid_b"].reshape(-1)
        if a.size != self.classes_.size or b.size != self.classes_.size or not np.all(np.isfinite(a) & np.isfinite(b)):
            raise HaraInputError(f"{source}: the calibration needs one finite sigmoid per class "
                                 f"({self.classes_.size}); the file has {a.size}.")
        self._sigmoid = (a, b)
        self._arrays = {k: arrays[k] for k in ("support_vectors", "dual_coef", "intercept", "n_support",
                                               "sigmoid_a", "sigmoid_b")}
        self.support_count_ = int(arrays["support_vectors"].shape[0])

    def _scores(self, inputs: ModelInputs) -> FloatArray:
        return calibrated_probabilities(self._engine(self._values(inputs)), *self._sigmoid)

    def _set_state(self, state: ModelState, *, source: str) -> None:
        self._check_stored_params()
        self._restore(state.arrays, source=source)


def calibrated_probabilities(scores: FloatArray, a: FloatArray, b: FloatArray) -> FloatArray:
    """Per-class sigmoids ``1 / (1 + exp(a f + b))`` normalized to sum to 1 (uniform where all are 0).

    As scikit-learn's ``CalibratedClassifierCV(method="sigmoid")`` for more than two classes.
    Compiled (:func:`hara.models.compiled.platt_probabilities`); :func:`reference_calibrated_probabilities`
    where kernels are off (the two agree to a few units in the last place).
    """
    from hara.jit import compiled_or_reference
    from hara.models import compiled

    values = np.ascontiguousarray(scores, dtype=np.float64)
    a64, b64 = np.asarray(a, dtype=np.float64), np.asarray(b, dtype=np.float64)

    def run_compiled() -> FloatArray:
        out: FloatArray = compiled.platt_probabilities(values, a64, b64)
        return out

    return compiled_or_reference("platt_probabilities", run_compiled,
                                 lambda: reference_calibrated_probabilities(values, a64, b64))


def reference_calibrated_probabilities(scores: FloatArray, a: FloatArray, b: FloatArray) -> FloatArray:
    """:func:`calibrated_probabilities` in NumPy and SciPy: the definition the kernel is tested against."""
    from scipy.special import expit

    probabilities = expit(-(scores * a + b))
    total = probabilities.sum(axis=1, keepdims=True)
    uniform = np.full_like(probabilities, 1.0 / probabilities.shape[1])
    return np.divide(probabilities, total, out=uniform, where=total != 0)
