"""The recognizer interface, the registry and model-file refusals, with a tiny model of its own."""

from __future__ import annotations

import json
import sys
import zipfile

import numpy as np
import pytest

from hara.data.datasets import Dataset, SessionInfo
from hara.data.inputs import SVM684
from hara.errors import HaraInputError
from hara.features import FEATURE_VERSION, SvmFeatures, svm_schema
from hara.labels import LabelVocabulary
from hara.models import ModelState, Recognizer, available, create, load_model, register
from hara.models.base import model_class, predict_from_scores
from hara.models.container import read_model_file, write_model_file


@register("test_centroid")
class CentroidRecognizer(Recognizer):
    """Nearest class mean on the 684 vector: the smallest recognizer there is."""

    input_kind = SVM684
    score_kind = "decision"

    def __init__(self, *, shrink: float = 0.0) -> None:
        self.shrink = shrink

    def _check_params(self) -> None:
        if not 0 <= self.shrink < 1:
            raise HaraInputError(f"shrink must lie in [0, 1). Got {self.shrink!r} instead.")

    def _fit(self, inputs, label_ids, *, validation, progress):
        self.means_ = np.stack([inputs.values[label_ids == c].mean(axis=0) for c in self.classes_])

    def _scores(self, inputs):
        return -((inputs.values[:, None, :] - self.means_[None]) ** 2).sum(axis=2)

    def _get_state(self):
        return ModelState(arrays={"means": self.means_})

    def _set_state(self, state, *, source):
        if state.arrays["means"].shape != (self.classes_.size, 684):
            raise HaraInputError(f"{source}: the means do not fit.")
        self.means_ = state.arrays["means"]


def _dataset(labels, *, vocabulary=None, seed=0):
    rng = np.random.default_rng(seed)
    labels = np.asarray(labels)
    values = rng.normal(size=(labels.size, 684)).astype(np.float32) + labels[:, None]
    return Dataset(vocabulary=vocabulary or LabelVocabulary(), sessions=(SessionInfo("s"),),
                   session_ids=np.zeros(labels.size, dtype=np.int64), times_s=np.arange(labels.size) / 10.0,
                   label_ids=labels, computed={"svm684": SvmFeatures.from_values(values)})


def test_registry_lists_the_models_and_refuses_unknown_names():
    names = available()
    for name in ("svm", "svm_ovr", "svm_proba", "svm_nogaze", "hgb", "test_centroid"):
        assert name in names
    with pytest.raises(HaraInputError, match="Unknown model 'svn'; the models are .*svm"):
        create("svn")
    with pytest.raises(HaraInputError, match="The model 'svm' has no parameter 'c'; its parameters are C, gamma"):
        create("svm", c=1.0)
    assert model_class("svm_nogaze").input_kind.name == "svm432"


def test_register_refuses_a_taken_name_and_bad_kinds():
    with pytest.raises(ValueError, match="taken"):
        @register("svm")
        class Other(CentroidRecognizer):
            pass
    with pytest.raises(ValueError, match="input_kind"):
        @register("test_bad_kind")
        class BadKind(CentroidRecognizer):
            input_kind = "pixels"


def test_estimator_contract():
    model = create("test_centroid", shrink=0.5)
    assert model.get_params() == {"shrink": 0.5}
    assert not hasattr(model, "classes_")  # __init__ only stores parameters
    assert model.set_params(shrink=0.1) is model and model.shrink == 0.1
    with pytest.raises(HaraInputError, match="no parameter 'beta'"):
        model.set_params(beta=1)
    with pytest.raises(HaraInputError, match="not fitted yet"):
        model.scores(_dataset([0, 1]))
    assert model.fit(_dataset([0, 1, 1])) is model
    with pytest.raises(HaraInputError, match=r"shrink must lie in \[0, 1\)"):
        create("test_centroid", shrink=2.0).fit(_dataset([0, 1]))


def test_fit_refuses_bad_training_data():
    with pytest.raises(HaraInputError, match="at least 2 labels; the training data has only 'reaching' \\(3 samples\\)"):
        create("test_centroid").fit(_dataset([1, 1, 1]))
    other = LabelVocabulary(("rest", "work"), "rest")
    with pytest.raises(HaraInputError, match="The validation data has the labels"):
        create("test_centroid").fit(_dataset([0, 1]), validation=_dataset([0, 1], vocabulary=other))


def test_scores_cover_the_vocabulary_and_absent_labels_score_lowest():
    train = _dataset([0, 0, 3, 3, 5, 5] * 5)
    model = create("test_centroid").fit(train)
    scores = model.scores(train)
    assert scores.shape == (30, 8)
    np.testing.assert_array_equal(model.classes_, [0, 3, 5])
    absent = [1, 2, 4, 6, 7]
    assert np.all(scores[:, absent] < scores[:, [0, 3, 5]].min(axis=1, keepdims=True))
    np.testing.assert_array_equal(model.predict(train), train.label_ids)
    np.testing.assert_array_equal(predict_from_scores(scores), model.predict(train))
    # Raw inputs work as well as a dataset.
    np.testing.assert_array_equal(model.scores(train.inputs("svm684")), scores)


def test_mismatched_inputs_are_refused_with_the_reason():
    model = create("test_centroid").fit(_dataset([0, 1] * 5))
    no_gaze = SvmFeatures.from_values(np.zeros((2, 432)), gaze=False)
    with pytest.raises(HaraInputError, match="The model 'test_centroid' reads 'svm684' inputs; these are 'svm432'"):
        model.scores(no_gaze)
    other = LabelVocabulary(("rest", "work"), "rest")
    with pytest.raises(HaraInputError, match=r"trained with the labels \['null', .*\]; the data has \['rest', 'work'\]"):
        model.scores(_dataset([0, 1], vocabulary=other))
    renamed = svm_schema(gaze=True)
    from dataclasses import replace

    shuffled = replace(renamed, columns=(renamed.columns[1], renamed.columns[0]) + renamed.columns[2:])
    with pytest.raises(HaraInputError, match="column 0 is 'gaze1.props.plane' instead of 'gaze1.props.movable'"):
        model.scores(SvmFeatures(np.zeros(1), np.zeros((1, 684)), np.ones((1, 684), dtype=bool), shuffled))
    stale = replace(renamed, version="hara-features-0")
    with pytest.raises(HaraInputError, match="trained on features of version 'hara-features-1'; these are 'hara-features-0'"):
        model.scores(SvmFeatures(np.zeros(1), np.zeros((1, 684)), np.ones((1, 684), dtype=bool), stale))


def test_save_and_load_round_trip(tmp_path):
    train = _dataset([0, 1, 2] * 10)
    model = create("test_centroid", shrink=0.25).fit(train)
    model.training_ = {"note": "unit test"}
    path = tmp_path / "c.hara-model"
    model.save(path)
    back = load_model(path)
    assert isinstance(back, CentroidRecognizer) and back.shrink == 0.25
    assert back.vocabulary_ == model.vocabulary_ and back.n_train_ == 30 and back.training_ == {"note": "unit test"}
    np.testing.assert_array_equal(back.scores(train), model.scores(train))
    assert CentroidRecognizer.load(path).shrink == 0.25
    with pytest.raises(HaraInputError, match="already exists"):
        model.save(path)
    from hara.models.svm import SvmRecognizer

    with pytest.raises(HaraInputError, match="holds the model 'test_centroid', not a 'svm' model"):
        SvmRecognizer.load(path)


def _edit_config(path, change):
    """Rewrite a model file's config with fresh checksums (an edit the checksums cannot catch)."""
    contents = read_model_file(path)
    config = dict(contents.config)
    change(config)
    write_model_file(path, type(contents)(config=config, arrays=contents.arrays, blobs=contents.blobs), force=True)


def test_consistent_but_mismatched_files_are_refused(tmp_path):
    train = _dataset([0, 1, 2] * 10)
    path = tmp_path / "c.hara-model"
    create("test_centroid").fit(train).save(path)

    cases = [
        (lambda c: c.update(model="no_such_model"), "Unknown model 'no_such_model'"),
        (lambda c: c["inputs"].update(feature_version="hara-features-0"),
         f"made with features 'hara-features-0' .*this hara computes '{FEATURE_VERSION}'. Train the model again"),
        (lambda c: c["inputs"].update(kind="svm432"), "reads 'svm684' inputs, but the file says 'svm432'"),
        (lambda c: c.update(classes=[0, 1, 9]), r"classes \[0, 1, 9\] do not fit its 8 labels"),
        (lambda c: c["vocabulary"].update(background="idle"), "background label 'idle' is not one of the labels"),
        (lambda c: c["params"].update(alpha=1), "has no parameter 'alpha'"),
        (lambda c: c.pop("inputs"), "config is incomplete or malformed"),
    ]
    for change, message in cases:
        fresh = tmp_path / "fresh.hara-model"
        fresh.write_bytes(path.read_bytes())
        _edit_config(fresh, change)
        with pytest.raises(HaraInputError, match=message):
            load_model(fresh)


def test_arrays_that_do_not_fit_are_refused(tmp_path):
    path = tmp_path / "c.hara-model"
    create("test_centroid").fit(_dataset([0, 1] * 5)).save(path)
    contents = read_model_file(path)
    arrays = dict(contents.arrays, means=np.zeros((2, 10)))
    write_model_file(path, type(contents)(config=contents.config, arrays=arrays, blobs={}), force=True)
    with pytest.raises(HaraInputError, match=f"^{path}: the means do not fit"):
        load_model(path)


def test_tampered_model_file_is_refused(tmp_path):
    path = tmp_path / "c.hara-model"
    create("test_centroid").fit(_dataset([0, 1] * 5)).save(path)
    with zipfile.ZipFile(path) as archive:
        members = {i.filename: archive.read(i) for i in archive.infolist()}
    config = json.loads(members["config.json"])
    config["vocabulary"]["names"][1] = "waving"
    members["config.json"] = json.dumps(config).encode()
    with zipfile.ZipFile(path, "w") as archive:
        for name, data in members.items():
            archive.writestr(name, data)
    with pytest.raises(HaraInputError, match="modified after it was written: 'config.json' does not match its checksum"):
        load_model(path)


# ----------------------------------------------------------------------------------------
# A real `svm` model file, damaged, edited or applied to data it was not trained for.


def _saved_svm(tmp_path):
    train = _dataset([0, 1, 2] * 10)
    path = tmp_path / "svm.hara-model"
    create("svm").fit(train).save(path)
    return train, path


def _rewrite_members(path, change, *, fresh_checksums):
    """Rewrite a model zip with ``change(members)`` applied; ``fresh_checksums`` mimics an editor who knows the format."""
    import hashlib

    with zipfile.ZipFile(path) as archive:
        members = {i.filename: archive.read(i) for i in archive.infolist()}
    change(members)
    if fresh_checksums:
        members["checksums.json"] = json.dumps({name: hashlib.sha256(data).hexdigest() for name, data in members.items()
                                                if name != "checksums.json"}).encode()
    with zipfile.ZipFile(path, "w") as archive:  # zipfile writes a matching CRC: only hara's checksums can tell
        for name, data in members.items():
            archive.writestr(name, data)


def test_a_flipped_byte_in_the_support_vectors_is_refused(tmp_path):
    train, path = _saved_svm(tmp_path)
    before = load_model(path).scores(train)

    def flip_last_byte(members):
        data = bytearray(members["arrays/support_vectors.npy"])
        data[-1] ^= 0x01  # the lowest mantissa bit of the last float32 feature of the last support vector
        members["arrays/support_vectors.npy"] = bytes(data)

    broken = tmp_path / "flipped.hara-model"
    broken.write_bytes(path.read_bytes())
    _rewrite_members(broken, flip_last_byte, fresh_checksums=False)
    with pytest.raises(HaraInputError, match=f"^{broken}: the model file was modified after it was written: "
                                             r"'arrays/support_vectors\.npy' does not match its checksum"):
        load_model(broken)
    # The same flip with recomputed checksums loads: the file is then a different, consistent model.
    _rewrite_members(broken, flip_last_byte, fresh_checksums=True)
    after = load_model(broken).scores(train)
    assert after.shape == before.shape and np.abs(after - before).max() < 1e-3


def test_an_edited_array_header_is_refused(tmp_path):
    _, path = _saved_svm(tmp_path)
    vectors = read_model_file(path).arrays["support_vectors"]
    count = vectors.shape[0]
    assert vectors.shape == (count, 684)

    def transpose_header(members):
        data = members["arrays/support_vectors.npy"]
        old, new = f"({count}, 684)".encode(), f"(684, {count})".encode()
        assert data.count(old) == 1 and len(old) == len(new)
        members["arrays/support_vectors.npy"] = data.replace(old, new)

    edited = tmp_path / "header.hara-model"
    edited.write_bytes(path.read_bytes())
    _rewrite_members(edited, transpose_header, fresh_checksums=False)
    with pytest.raises(HaraInputError, match=r"'arrays/support_vectors\.npy' does not match its checksum"):
        load_model(edited)
    # An editor who also recomputes the checksums is stopped by the SVM's own consistency check.
    edited.write_bytes(path.read_bytes())
    _rewrite_members(edited, transpose_header, fresh_checksums=True)
    with pytest.raises(HaraInputError, match=f"^{edited}: the support vectors \\(\\(684, {count}\\)\\) do not fit "
                                             "the support counts"):
        load_model(edited)


def test_a_loaded_model_refuses_data_with_other_labels_or_features(tmp_path):
    train, path = _saved_svm(tmp_path)
    model = load_model(path)
    other = LabelVocabulary(("rest", "aim", "strike"), "rest")
    with pytest.raises(HaraInputError, match=r"^The model was trained with the labels \['null', 'reaching', .*\]; "
                                             r"the data has \['rest', 'aim', 'strike'\]\.$"):
        model.predict(_dataset([0, 1, 2], vocabulary=other))
    no_gaze = SvmFeatures.from_values(np.zeros((2, 432)), gaze=False)
    with pytest.raises(HaraInputError, match="^The model 'svm' reads 'svm684' inputs; these are 'svm432'"):
        model.scores(no_gaze)
    from dataclasses import replace

    schema = svm_schema(gaze=True)
    swapped = replace(schema, columns=schema.columns[:10] + (schema.columns[11], schema.columns[10]) + schema.columns[12:])
    with pytest.raises(HaraInputError, match=f"column 10 is '{schema.columns[11]}' instead of '{schema.columns[10]}'"):
        model.scores(SvmFeatures(np.zeros(1), np.zeros((1, 684)), np.ones((1, 684), dtype=bool), swapped))
    newer = replace(schema, version="hara-features-2")
    with pytest.raises(HaraInputError, match="trained on features of version 'hara-features-1'; these are "
                                             "'hara-features-2'. Train the model again"):
        model.scores(SvmFeatures(np.zeros(1), np.zeros((1, 684)), np.ones((1, 684), dtype=bool), newer))
    # The data it was trained for still goes through.
    np.testing.assert_array_equal(model.predict(train), create("svm").fit(train).predict(train))


def _as_written_by(path, *, hara_version, format_version=None, feature_version=None):
    """The file as a later hara would have written it (consistent checksums)."""

    def later(members):
        config = json.loads(members["config.json"])
        config["hara_version"] = hara_version
        if format_version is not None:
            config["format_version"] = format_version
        if feature_version is not None:
            config["inputs"]["feature_version"] = feature_version
        members["config.json"] = json.dumps(config).encode()

    _rewrite_members(path, later, fresh_checksums=True)


def test_files_from_a_future_hara_are_refused_when_their_format_or_features_are_newer(tmp_path):
    train, path = _saved_svm(tmp_path)
    newer_format = tmp_path / "format.hara-model"
    newer_format.write_bytes(path.read_bytes())
    _as_written_by(newer_format, hara_version="99.0", format_version=2)
    with pytest.raises(HaraInputError, match=f"^{newer_format}: model file format version 2 is not supported; this "
                                             r"hara \(version .*\) reads versions up to 1\.$"):
        load_model(newer_format)
    newer_features = tmp_path / "features.hara-model"
    newer_features.write_bytes(path.read_bytes())
    _as_written_by(newer_features, hara_version="99.0", feature_version="hara-features-2")
    with pytest.raises(HaraInputError, match=f"^{newer_features}: made with features 'hara-features-2' \\(hara 99.0\\); "
                                             f"this hara computes '{FEATURE_VERSION}'. Train the model again."):
        load_model(newer_features)
    # A later hara that wrote the same format and features: the version alone is no reason to refuse.
    same_format = tmp_path / "same.hara-model"
    same_format.write_bytes(path.read_bytes())
    _as_written_by(same_format, hara_version="99.0")
    np.testing.assert_array_equal(load_model(same_format).scores(train), load_model(path).scores(train))


def test_a_model_fitted_with_another_solver_loads_without_that_solver(tmp_path, monkeypatch):
    """Scores come from the stored arrays: a model fitted with scikit-learn-intelex needs no sklearnex to load."""
    monkeypatch.setitem(sys.modules, "sklearnex", None)  # as if scikit-learn-intelex were not installed
    monkeypatch.setitem(sys.modules, "sklearnex.svm", None)
    train, path = _saved_svm(tmp_path)
    with pytest.raises(HaraInputError, match="The solver 'sklearnex' needs scikit-learn-intelex: pip install"):
        create("svm", solver="sklearnex").fit(train)
    for solver, outcome in (("sklearnex", None), ("thunder", "Unknown SVM solver 'thunder'; the solvers are libsvm")):
        edited = tmp_path / f"{solver}.hara-model"
        edited.write_bytes(path.read_bytes())
        _edit_config(edited, lambda config, solver=solver: config["params"].update(solver=solver))
        if outcome is None:
            model = load_model(edited)
            assert model.solver == "sklearnex"
            np.testing.assert_array_equal(model.scores(train), load_model(path).scores(train))
        else:
            with pytest.raises(HaraInputError, match=f"^{edited}: {outcome}"):
                load_model(edited)
