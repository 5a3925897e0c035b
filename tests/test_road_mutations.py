"""Property-based input test: every mutant of a valid ROAD file (deleted keys, wrong types,
out-of-range ids and boxes, truncated text) is either rejected with a one-line
:class:`InputError` or read into a valid summary, never another exception.

200 examples in ``make test``; ``pytest -m slow tests/test_road_mutations.py`` runs 5,000.
"""

from __future__ import annotations

import copy
import json

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from sglib.core.errors import InputError
from sglib.data.road import ANNOTATION_FILE, load_annotations
from sglib.data.windows import make_windows, summarize

from conftest import ROAD_MINI

VALID = json.loads((ROAD_MINI / ANNOTATION_FILE).read_text())
TEXT = (ROAD_MINI / ANNOTATION_FILE).read_text()
WRONG_VALUES = st.one_of(
    st.none(),
    st.booleans(),
    st.integers(-(10**6), 10**6),
    st.floats(allow_nan=True),
    st.text(max_size=5),
    st.just([]),
    st.just({}),
    st.lists(st.integers(-5, 50), max_size=4),
)


def _paths(obj, prefix=()):
    """Every (path to a container, key) in a JSON object, depth first."""
    items = obj.items() if isinstance(obj, dict) else enumerate(obj) if isinstance(obj, list) else ()
    for key, value in items:
        yield prefix, key
        yield from _paths(value, prefix + (key,))


PATHS = list(_paths(VALID))


def _get(obj, path):
    for key in path:
        obj = obj[key]
    return obj


@st.composite
def mutants(draw) -> str:
    """The text of a mutated ROAD file: 1-3 edits of the parsed JSON, or a truncated text."""
    if draw(st.integers(0, 9)) == 0:
        return TEXT[: draw(st.integers(0, len(TEXT) - 1))]
    data = copy.deepcopy(VALID)
    for _ in range(draw(st.integers(1, 3))):
        path, key = draw(st.sampled_from(PATHS))
        try:
            parent = _get(data, path)
            parent[key]
        except (KeyError, IndexError, TypeError):
            continue  # an earlier edit removed or replaced this part
        if not isinstance(parent, (dict, list)):
            continue  # an earlier edit replaced the container by a string
        edit = draw(st.sampled_from(("delete", "replace", "shift")))
        if edit == "delete":
            del parent[key]
        elif edit == "replace":
            parent[key] = draw(WRONG_VALUES)
        elif isinstance(parent[key], (int, float)) and not isinstance(parent[key], bool):
            parent[key] = parent[key] + draw(st.sampled_from((-2, -1, 1, 100, 1.5, -0.6)))
    return json.dumps(data)


def _check(text: str, tmp_path) -> None:
    root = tmp_path / "road"
    root.mkdir(exist_ok=True)
    (root / ANNOTATION_FILE).write_text(text)
    try:
        ann = load_annotations(root)
        summary = summarize(ann, make_windows(ann, downsample=5, seq_len=5, stride=None))
    except InputError as error:
        message = str(error)
        assert "\n" not in message and str(root / ANNOTATION_FILE) in message, message
        return
    assert summary["samples"] >= 0 and all(count >= 0 for count in summary["label_counts"].values()), summary


SETTINGS = dict(
    deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow], derandomize=True
)


@settings(max_examples=200, **SETTINGS)
@given(text=mutants())
def test_mutated_road_files_give_input_error_or_a_valid_summary(text, tmp_path):
    _check(text, tmp_path)


@pytest.mark.slow
@settings(max_examples=5000, **SETTINGS)
@given(text=mutants())
def test_mutated_road_files_many(text, tmp_path):
    _check(text, tmp_path)
