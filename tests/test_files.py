"""master.files: the one atomic writer and the one JSON rule."""

import json
import math

import numpy as np
import pytest

from master.files import FileFormatError, atomic_write, json_safe, read_json, \
    read_json_or_none, write_json


def test_non_finite_numbers_are_written_as_null_everywhere(tmp_path):
    path = tmp_path / "a" / "b.json"
    write_json(path, {"x": math.nan, "y": [1.0, math.inf, -math.inf], "z": (np.float64(2.5),),
                      "n": np.int64(3), "arr": np.array([1.0, np.nan])})
    assert json.loads(path.read_text()) == {"x": None, "y": [1.0, None, None], "z": [2.5],
                                            "n": 3, "arr": [1.0, None]}
    assert not list(tmp_path.rglob("*.part"))


def test_json_safe_keeps_what_json_holds():
    data = {"a": 1, "b": "text", "c": [True, None, 0.1]}
    assert json_safe(data) == data


def test_atomic_write_replaces_the_whole_file(tmp_path):
    path = tmp_path / "f.txt"
    atomic_write(path, "old")
    atomic_write(path, b"new")
    assert path.read_bytes() == b"new"


@pytest.mark.parametrize("content, words", [(None, "no such file"),
                                            ('{"a": ', "not valid JSON")])
def test_read_json_names_the_file_and_the_fault(tmp_path, content, words):
    path = tmp_path / "x.json"
    if content is not None:
        path.write_text(content)
    with pytest.raises(FileFormatError, match=words) as err:
        read_json(path)
    assert str(path) in str(err.value)
    assert read_json_or_none(path) is None
