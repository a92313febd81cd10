"""Every parameter set in config/models/ is complete, cites its source and builds its model(s)."""

import re

import numpy as np
import pytest
from conftest import REPO_ROOT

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


def reference_keys() -> set[str]:
    """Return the keys REFERENCES.md defines (one ``### `key``` heading per paper)."""
    text = (REPO_ROOT / "REFERENCES.md").read_text()
    return set(re.findall(r"^### `([a-z][a-z0-9_]*)`$", text, flags=re.MULTILINE))


def cited_key(citation: str) -> str:
    """Return the key a citation starts with: ``beregi2019brush, eqs (2)-(12)`` -> ``beregi2019brush``."""
    return re.split(r"[,;:\s]", citation.strip(), maxsplit=1)[0]


def test_references_define_keys():
    assert len(reference_keys()) >= 5


@pytest.mark.parametrize("name", SETS)
def test_parameter_set_paper_is_a_key_of_references_md(name):
    paper = str(get_parameter_set(name).source["paper"])
    assert cited_key(paper) in reference_keys(), f"{name}: paper {paper!r} is no key of REFERENCES.md"
    assert not re.search(r"\.txt\b|/", paper), f"{name}: paper {paper!r} names a file"


@pytest.mark.parametrize("name", model_names())
def test_model_source_starts_with_a_key_of_references_md(name):
    source = model_class(name).source
    assert cited_key(source) in reference_keys(), f"{name}: source {source!r} starts with no key"
    # Every paper the citation names (one per ';'-separated part that names one) is a key.
    for part in source.split(";"):
        first = cited_key(part)
        if re.fullmatch(r"[a-z]+[0-9]{4}[a-z]+|[a-z]+_[a-z_]+", first):
            assert first in reference_keys(), f"{name}: {first!r} in {source!r} is no key"
    assert ".txt" not in source and "/" not in source


def _message(params) -> str:
    with pytest.raises(ParameterError) as info:
        create_model("rigid_caster", None, params)
    return str(info.value)


@pytest.mark.parametrize(
    "value, expected",
    [
        (float("nan"), "must be finite, got nan;"),
        (np.float64("nan"), "must be finite, got nan;"),
        (np.array([0.1, np.inf]), "must be finite, got inf at ensemble index 1;"),
        (-0.3, "caster_length' = -0.3 m is outside"),
        (np.float64(-0.3), "caster_length' = -0.3 m is outside"),
        (np.array([[0.1, 0.2], [-0.5, 0.3]]), "= -0.5 m at ensemble index (1, 0) is outside"),
        (np.str_("abc"), "must be a number in (0, inf) m, got 'abc'"),
    ],
)
def test_parameter_error_prints_plain_numbers_not_numpy_reprs(value, expected):
    message = _message({"caster_length": value})
    assert expected in message, message
    assert "array(" not in message and "np.float64" not in message and "np.str_" not in message
    assert message.startswith("parameter 'caster_length'")
