"""The strict JSON loader: every refusal is the caller's typed error naming file and line."""

from __future__ import annotations

import json

import pytest

from bayesprog.errors import BayesProgError, FileFormatError
from fingerprint_slam.io import strict_json
from fingerprint_slam.io.strict_json import MAX_DEPTH, load_json_file, loads_json


class MyError(FileFormatError):
    """A reader's own error type."""


def _refused(data, fragment: str, line: int | None = None) -> MyError:
    with pytest.raises(MyError) as err:
        loads_json(data, origin="f.json", error=MyError)
    message = str(err.value)
    assert isinstance(err.value, BayesProgError)
    assert message.startswith("f.json: ") and fragment in message, message
    assert err.value.line == line and err.value.source == "f.json"
    return err.value


def test_plain_json_loads_as_json_loads_does():
    text = '{"a": [1, 2.5, -3e2, true, null, "x\\u00e9\\ud83d\\ude00"], "b": {"c": []}}'
    assert loads_json(text) == json.loads(text)
    assert loads_json(text.encode()) == json.loads(text)


def test_deep_nesting_is_refused_before_the_parser_recurses():
    _refused(b"[" * 100_000, f"nested deeper than {MAX_DEPTH} levels (MAX_DEPTH) at line 1", 1)
    _refused(b'{"a":\n' * 500 + b"1", "nested deeper", MAX_DEPTH + 1)
    ok = "[" * MAX_DEPTH + "]" * MAX_DEPTH
    assert loads_json(ok) is not None
    # brackets inside strings are not nesting
    assert loads_json(json.dumps(["[" * 1000])) == ["[" * 1000]


def test_long_integers_and_non_finite_numbers_are_refused_with_their_line():
    _refused('{\n"a":\n' + "9" * 5000 + "}", "integer of 5000 digits, above the limit of 100", 3)
    _refused("[1,\n" + "1" + "0" * 400 + "]", "integer of 401 digits", 2)
    _refused("[1,\n\n1e400]", "number 1e400 is beyond the float range at line 3", 3)
    _refused("[-1e400]", "number -1e400 is beyond the float range", 1)
    for constant in ("NaN", "Infinity", "-Infinity"):
        _refused(f"[0,\n{constant}]", f"{constant} is not a finite number", 2)
    assert loads_json("[" + "1" * 100 + "]") == [int("1" * 100)]


def test_numbers_inside_strings_do_not_confuse_the_line():
    error = _refused('{"x": "1e400",\n "y": 1e400}', "1e400 is beyond", 2)
    assert error.line == 2


def test_duplicate_keys_and_lone_surrogates_are_refused():
    _refused('{"a": 1, "a": 2}', "duplicate key 'a' in one object")
    _refused('["ok",\n"\\ud800"]', "lone surrogate \\ud800 in a string", 2)
    _refused('["\\udc00\\ud800"]', "lone surrogate \\udc00", 1)
    assert loads_json('["\\\\ud800"]') == ["\\ud800"]  # an escaped backslash, not an escape


def test_utf8_and_syntax_errors_name_line_and_column():
    _refused(b'{\n  "a": "caf\xe9"}', "not UTF-8 text at line 2, column 12 (invalid continuation",
             2)
    _refused('{\n  "a": [1, 2', "invalid JSON at line 2, column", 2)
    error = _refused('{"a": 1', "(the file looks truncated)", 1)
    assert "Expecting" in str(error)
    _refused(12, "expected bytes or str, got int")


def test_files_too_large_are_refused_before_reading(tmp_path, monkeypatch):
    path = tmp_path / "big.json"
    path.write_text("[" + "0," * 100 + "0]")
    monkeypatch.setattr(strict_json, "MAX_BYTES", 64)
    with pytest.raises(MyError, match=r"big.json: 203 bytes, above the limit of 64 \(MAX_BYTES\)"):
        load_json_file(path, error=MyError)
    with pytest.raises(FileNotFoundError):
        load_json_file(tmp_path / "missing.json", error=MyError)
