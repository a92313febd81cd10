"""Properties every model declares about itself hold."""

import numpy as np
import pytest

from shimmy_ros.errors import ParameterError
from shimmy_ros.models import create_model, model_class, model_names, parameter_sets


def _first_set(name: str) -> str:
    return sorted(parameter_sets(name))[0]


@pytest.mark.parametrize("name", model_names())
def test_roots_take_ensembles_is_true_exactly_where_ensemble_roots_equal_single_point_roots(name):
    pset = _first_set(name)
    speed = create_model(name, pset).params["towing_speed"]
    factors = np.array([0.5, 1.0, 1.5])
    singles = [
        np.asarray(create_model(name, pset, {"towing_speed": speed * f}).characteristic_roots())
        for f in factors
    ]
    if model_class(name).roots_take_ensembles:
        together = np.asarray(
            create_model(name, pset, {"towing_speed": speed * factors}).characteristic_roots()
        )
        assert together.shape[0] == factors.size
        for i, single in enumerate(singles):
            assert np.allclose(together[i, :2], single[:2], rtol=1e-8, atol=1e-9)
    else:
        with pytest.raises(ValueError):  # ParameterError: a one-point model says so
            create_model(name, pset, {"towing_speed": speed * factors}).characteristic_roots()


def test_a_misspelt_model_parameter_is_refused_naming_the_one_meant():
    with pytest.raises(ParameterError) as error:
        create_model("rigid_caster", "takacs2005_trolley", {"caster_lenght": 0.03})
    assert "caster_lenght (did you mean 'caster_length'?)" in str(error.value)
    with pytest.raises(ParameterError) as error:
        create_model("rigid_caster", "takacs2005_trolley", {"zzz": 1.0})
    assert "did you mean" not in str(error.value) and "known: caster_cg_distance" in str(error.value)
