"""Trajectory and intention predictors behind one interface (see :mod:`.base`)."""

from crowdnav_mif.predictors.base import (
    ENTRY_POINT_GROUP,
    Prediction,
    Predictor,
    PredictorEntry,
    PredictorError,
    available_predictors,
    env_predictor_names,
    gives_forecasts,
    is_ground_truth,
    make_predictor,
    portable_name,
    predictor_cache_key,
    predictor_class,
    predictor_entry,
    register_predictor,
    single_sample_prediction,
    uniform_belief,
)
from crowdnav_mif.predictors.identity import predictor_identity

__all__ = [
    "ENTRY_POINT_GROUP",
    "Prediction",
    "Predictor",
    "PredictorEntry",
    "PredictorError",
    "available_predictors",
    "env_predictor_names",
    "gives_forecasts",
    "is_ground_truth",
    "make_predictor",
    "portable_name",
    "predictor_cache_key",
    "predictor_class",
    "predictor_entry",
    "predictor_identity",
    "register_predictor",
    "single_sample_prediction",
    "uniform_belief",
]
