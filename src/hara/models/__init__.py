"""Recognizers behind one interface (:mod:`hara.models.base`).

==================  ===========  =================================================================
name                input kind   model
==================  ===========  =================================================================
``svm``             svm684       RBF SVC, one-vs-one inside, scores in one-vs-rest shape (thesis 4.1)
``svm_ovr``         svm684       one-vs-rest wrapper of binary RBF SVCs
``svm_proba``       svm684       the SVC with per-class sigmoid (Platt) calibration: probabilities
``svm_nogaze``      svm432       ``svm`` on the vector without gaze (the thesis's baseline)
``hgb``             svm684       histogram gradient-boosted trees (not in the thesis)
``hgb_relations``   relations    ``hgb`` on every hand-object and object-object relation of the scene
``baseline``        positions    ``hgb`` on hand and object positions and 0.25 s velocities (plain baseline)
``lstm*``           sequence     the LSTMs (issue 7: ``lstm``, ``lstm_structural``, ...), with torch
==================  ===========  =================================================================

>>> from hara.models import create, load_model
>>> model = create("svm").fit(train)            # doctest: +SKIP
>>> model.save("svm.hara-model")                # doctest: +SKIP
>>> load_model("svm.hara-model").predict(val)   # doctest: +SKIP
"""

from hara.data.inputs import InputSpec, ModelInputs
from hara.models.base import (
    ModelState,
    Recognizer,
    TrainingData,
    available,
    create,
    load_model,
    model_class,
    model_file_info,
    predict_from_scores,
    register,
    unavailable,
)
from hara.models.container import ModelFile, read_model_file, write_model_file

__all__ = [
    "InputSpec", "ModelFile", "ModelInputs", "ModelState", "Recognizer", "TrainingData", "available", "create",
    "load_model", "model_class", "model_file_info", "predict_from_scores", "read_model_file", "register",
    "unavailable", "write_model_file",
]
