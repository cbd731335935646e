"""The predictor registry: names, module:Class references, plug-in identity, validation."""

from __future__ import annotations

import numpy as np
import pytest

from crowdnav_mif.predictors import (
    Prediction,
    Predictor,
    PredictorError,
    make_predictor,
    portable_name,
    predictor_cache_key,
    predictor_class,
    predictor_entry,
    register_predictor,
    uniform_belief,
)
from crowdnav_mif.predictors import identity as ident_mod
from crowdnav_mif.predictors.base import name_identity

PLUGIN = '''
import numpy as np
from crowdnav_mif.predictors import Prediction, Predictor, uniform_belief


class Held(Predictor):
    name = "held-{tag}"

    def _predict(self, ids, histories, horizon):
        n = len(ids)
        last = np.stack([h[-1] for h in histories])
        pos = np.repeat(last[:, None, None], horizon, axis=2)
        return Prediction(ids=ids.copy(), positions=pos, weights=np.ones((n, 1)),
                          intention=np.full((n, 1), -1, np.int64), belief=uniform_belief(n))


class BadWeights(Held):
    name = "bad-weights"

    def _predict(self, ids, histories, horizon):
        p = super()._predict(ids, histories, horizon)
        return Prediction(p.ids, p.positions, 0.5 * p.weights, p.intention, p.belief)
'''


@pytest.fixture(autouse=True)
def _own_registry(monkeypatch):
    """Names registered by a test are gone after it (other tests list the known names)."""
    from crowdnav_mif.predictors import base

    monkeypatch.setattr(base, "_REGISTRY", dict(base._REGISTRY))


@pytest.fixture()
def plugin_pkg(tmp_path, monkeypatch):
    """An importable package ``tmp_plugin_pkg`` outside this project (its source editable)."""
    pkg = tmp_path / "tmp_plugin_pkg"
    pkg.mkdir()
    (pkg / "__init__.py").write_text(PLUGIN.format(tag="a"))
    monkeypatch.syspath_prepend(str(tmp_path))
    yield pkg
    import sys

    for name in [m for m in sys.modules if m.startswith("tmp_plugin_pkg")]:
        del sys.modules[name]
    ident_mod._IDENTITY.clear()


def test_env_sources_are_entries_with_properties():
    none, oracle, cv = predictor_entry("none"), predictor_entry("oracle"), predictor_entry("cv")
    assert (none.forecasts, none.ground_truth, none.has_class) == (False, False, False)
    assert (oracle.forecasts, oracle.ground_truth, oracle.has_class) == (True, True, False)
    assert (cv.origin, cv.has_class, cv.portable) == ("builtin", True, True)
    with pytest.raises(KeyError, match="forecast source of the env"):
        predictor_class("oracle")


def test_unknown_and_broken_references_name_the_problem():
    with pytest.raises(KeyError, match="unknown predictor 'nope'.*package.module:Class"):
        predictor_class("nope")
    with pytest.raises(KeyError, match="cannot import module 'no_such_mod_x'"):
        predictor_class("no_such_mod_x:P")
    with pytest.raises(KeyError, match="os:path is not a Predictor subclass"):
        predictor_class("os:path")
    with pytest.raises(KeyError, match="module 'numpy' has no 'Nope'"):
        predictor_class("numpy:Nope")


def test_module_class_reference_resolves_and_carries_identity(plugin_pkg):
    p = make_predictor("tmp_plugin_pkg:Held")
    assert type(p).__name__ == "Held" and predictor_entry("tmp_plugin_pkg:Held").portable
    key = predictor_cache_key(p)
    ident = key["identity"]
    assert ident["class"] == "tmp_plugin_pkg:Held"
    assert ident["distribution"] is None and ident["version"] is None  # not installed
    assert len(ident["source_sha256"]) == 64
    assert p.cache_key()["identity"] == ident
    assert name_identity("tmp_plugin_pkg:Held") == ident
    assert name_identity("cv") is None and "identity" not in make_predictor("cv").cache_key()


def test_editing_a_plugin_changes_its_identity(plugin_pkg):
    before = name_identity("tmp_plugin_pkg:Held")["source_sha256"]
    (plugin_pkg / "helpers.py").write_text("X = 1\n")  # any file of the package counts
    ident_mod._IDENTITY.clear()  # a new process computes it afresh
    after = name_identity("tmp_plugin_pkg:Held")["source_sha256"]
    assert after != before


def test_validation_names_the_plugin_and_the_field(plugin_pkg):
    p = make_predictor("tmp_plugin_pkg:BadWeights")
    p.reset(np.random.default_rng(0))
    p.update([1, 2], np.zeros((2, 2)))
    with pytest.raises(PredictorError, match=r"predictor 'bad-weights' \(tmp_plugin_pkg:"
                       r"BadWeights\): Prediction.weights rows must be >= 0 and sum to 1 "
                       r"\(row 0 sums to 0.5\)"):
        p.predict(4)


@pytest.mark.parametrize(("field", "value", "message"), [
    ("positions", np.zeros((2, 1, 4)), r"Prediction.positions must have shape \(n_peds, "),
    ("belief", np.full((2, 34), np.nan), "Prediction.belief has NaN or inf"),
    ("intention", np.zeros((2, 1)), "Prediction.intention must be integer"),
    ("ids", np.array([1, 2, 3]), r"Prediction.ids must have shape \(2,\), got \(3,\)"),
])
def test_each_field_is_checked(field, value, message):
    good = {"ids": np.array([1, 2]), "positions": np.zeros((2, 1, 4, 2)),
            "weights": np.ones((2, 1)), "intention": np.full((2, 1), -1),
            "belief": uniform_belief(2)}
    with pytest.raises(PredictorError, match="^who: " + message):
        Prediction(**{**good, field: value}).validate("who", 4)
    with pytest.raises(PredictorError, match="has horizon 4, 5 steps were asked for"):
        Prediction(**good).validate("who", 5)


def test_runtime_names_become_module_class_for_workers(plugin_pkg):
    import tmp_plugin_pkg

    register_predictor("tmp-held")(tmp_plugin_pkg.Held)
    assert predictor_entry("tmp-held").origin == "registered"
    assert portable_name("tmp-held") == "tmp_plugin_pkg:Held"
    assert portable_name("cv") == "cv" and portable_name("none") == "none"

    @register_predictor("tmp-local")
    class Local(Predictor):
        name = "tmp-local"

        def _predict(self, ids, histories, horizon):
            raise NotImplementedError

    with pytest.raises(PredictorError, match="'tmp-local' .* is registered in this process "
                       "only.*entry-point group crowdnav_mif.predictors"):
        portable_name("tmp-local")
    with pytest.raises(ValueError, match="reserved or a reference"):
        register_predictor("none")(Local)


def test_planner_cells_send_portable_names_to_workers(plugin_pkg):
    import tmp_plugin_pkg
    from crowdnav_mif.agents.benchmark import cell_key, planner_cell, portable_cell

    register_predictor("tmp-held2")(tmp_plugin_pkg.Held)
    cell = planner_cell("tmp-held2", 1, 2)
    ported = portable_cell(cell)
    assert ported["label"] == "mpc + tmp-held2"
    assert ported["env"]["observation"]["predictor"] == "tmp_plugin_pkg:Held"
    key = cell_key(ported)
    (plugin_pkg / "__init__.py").write_text(PLUGIN.format(tag="b"))
    ident_mod._IDENTITY.clear()
    assert cell_key(ported) != key  # an edited plug-in never reuses a cached cell
    builtin = planner_cell("cv", 1, 2)
    assert portable_cell(builtin) == builtin
