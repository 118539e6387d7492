"""Every JSON file the project writes is strict JSON: an undefined value is ``null``, never ``NaN``/``Infinity``."""

import json
import math

import numpy as np
import pytest

from cablequad.simulation.io import dumps_json, write_json
from helpers import read_json, strict_json

UNDEFINED = {"settling_time_s": float("nan"), "peak": np.float64("nan"), "bound": float("inf"),
             "low": -np.inf, "rows": [[1.0, float("nan")], (2.5, np.float64(3.0))], "name": "x", "n": 3,
             "ok": True, "none": None}


def test_undefined_values_are_written_as_null(tmp_path):
    path = write_json(UNDEFINED, tmp_path / "summary.json")
    got = read_json(path)
    assert got == {"settling_time_s": None, "peak": None, "bound": None, "low": None,
                   "rows": [[1.0, None], [2.5, 3.0]], "name": "x", "n": 3, "ok": True, "none": None}
    assert strict_json(dumps_json(UNDEFINED)) == got


def test_finite_values_are_written_as_before():
    obj = {"a": 0.1, "v": [1.0, -2.5e-7, 3], "m": [[1.0, 0.0], [0.0, 1.0]], "s": "NaN"}
    text = dumps_json(obj)
    assert strict_json(text) == obj
    assert '"v": [1.0, -2.5e-07, 3]' in text and "[1.0, 0.0]" in text  # number lists stay on one line


def test_the_strict_reader_refuses_what_python_accepts():
    with pytest.raises(ValueError, match="NaN"):
        strict_json('{"a": NaN}')
    assert math.isnan(json.loads('{"a": NaN}')["a"])
