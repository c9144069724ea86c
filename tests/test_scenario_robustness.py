"""Scenario loading never fails otherwise than by refusing: mutated documents, random files
(hypothesis; common.world.scenario)."""
from __future__ import annotations

import copy
import json
import sys
import tempfile
import tomllib
from pathlib import Path

from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # run without installing the package

from common.world.model import Scenario  # noqa: E402
from common.world.scenario import (  # noqa: E402
    ScenarioError,
    builtin_names,
    builtin_path,
    load_scenario,
    scenario_from_dict,
)
from helpers import base_scenario_dict  # noqa: E402

BASES = ([tomllib.loads(builtin_path(n).read_text()) for n in builtin_names()]
         + [base_scenario_dict()])

_scalars = (
    st.none() | st.booleans() | st.integers() | st.integers(min_value=10**300, max_value=10**400)
    | st.floats() | st.floats(min_value=-2, max_value=2) | st.text(max_size=6)
    | st.sampled_from(["ring", "parallel", "r1", "A", "a b", ""])
)
_junk = st.recursive(
    _scalars,
    lambda inner: st.lists(inner, max_size=5)
    | st.dictionaries(st.sampled_from(["id", "start", "polygon", "xmin", "degree", "x"]) | st.text(max_size=4),
                      inner, max_size=3),
    max_leaves=10,
)


def _slots(node, out=None):
    """Every (container, key) pair of a nested document."""
    out = [] if out is None else out
    if isinstance(node, dict):
        for key, value in node.items():
            out.append((node, key))
            _slots(value, out)
    elif isinstance(node, list):
        for index, value in enumerate(node):
            out.append((node, index))
            _slots(value, out)
    return out


def _mutate(data, doc):
    for _ in range(data.draw(st.integers(1, 4), label="n")):
        slots = _slots(doc)
        if not slots:
            break
        container, key = data.draw(st.sampled_from(slots), label="slot")
        op = data.draw(st.sampled_from(["delete", "junk", "extra", "nudge"]), label="op")
        if op == "delete":
            del container[key]
        elif op == "junk":
            container[key] = data.draw(_junk, label="junk")
        elif op == "nudge" and isinstance(container[key], float):
            container[key] = container[key] + data.draw(st.floats(-1, 1), label="delta")
        elif isinstance(container[key], dict):
            container[key][data.draw(st.text(max_size=6), label="newkey")] = data.draw(_junk)
        elif isinstance(container[key], list):
            container[key].append(data.draw(_junk, label="item"))
    return doc


def _load_or_refuse(fn, *args):
    try:
        result = fn(*args)
    except ScenarioError as exc:
        assert str(exc).count(": ") >= 2
        return None
    assert isinstance(result, Scenario)
    return result


FAST = settings(max_examples=200, deadline=None, suppress_health_check=[HealthCheck.too_slow])


@FAST
@given(data=st.data())
def test_mutated_dicts_load_or_refuse(data):
    doc = copy.deepcopy(data.draw(st.sampled_from(BASES), label="base"))
    _load_or_refuse(scenario_from_dict, _mutate(data, doc))


@FAST
@given(data=st.data())
def test_mutated_files_load_or_refuse(data):
    doc = _mutate(data, copy.deepcopy(data.draw(st.sampled_from(BASES), label="base")))
    with tempfile.TemporaryDirectory() as directory:
        path = Path(directory) / "mutated.json"
        path.write_text(json.dumps(doc))
        _load_or_refuse(load_scenario, path)


@FAST
@given(content=st.binary(max_size=200) | st.text(max_size=200).map(str.encode),
       suffix=st.sampled_from([".toml", ".json"]))
def test_random_file_content_is_refused(content, suffix):
    with tempfile.TemporaryDirectory() as directory:
        path = Path(directory) / f"junk{suffix}"
        path.write_bytes(content)
        _load_or_refuse(load_scenario, path)


@FAST
@given(text=st.text(alphabet="[]=\"'.,{}#\n abcdefgilmnoprstwxy0123456789-_", max_size=120))
def test_toml_like_text_is_refused_or_loaded(text):
    with tempfile.TemporaryDirectory() as directory:
        path = Path(directory) / "junk.toml"
        path.write_text(text)
        _load_or_refuse(load_scenario, path)
