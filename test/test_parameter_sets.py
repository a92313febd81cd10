"""Every parameter set in config/models/ is complete, cites its source and builds its model(s)."""

import pytest

from shimmy_ros.models import ParameterError, create_model, model_class, model_names, parameter_sets
from shimmy_ros.models.parameter_sets import check_parameter_set, get_parameter_set

SETS = sorted(parameter_sets())


def test_there_are_parameter_sets():
    assert SETS


@pytest.mark.parametrize("name", SETS)
def test_parameter_set_cites_its_source_and_builds(name):
    pset = get_parameter_set(name)
    assert pset.source.get("paper"), f"{name}: no paper cited"
    assert pset.source.get("where"), f"{name}: no table/equation cited"
    known = {m: {p.name for p in model_class(m).parameters} for m in pset.models}
    check_parameter_set(pset, known)
    for model in pset.models:
        assert model in model_names()
        create_model(model, name)


def test_unknown_set_and_wrong_model_are_rejected_with_names():
    with pytest.raises(ParameterError, match="no_such_set"):
        get_parameter_set("no_such_set")
    name = SETS[0]
    other = next(m for m in model_names() if m not in get_parameter_set(name).models)
    with pytest.raises(ParameterError, match=other):
        create_model(other, name)


def test_unknown_model_is_rejected_listing_known_models():
    with pytest.raises(ParameterError, match="known models: .*rigid_caster"):
        create_model("no_such_model")
