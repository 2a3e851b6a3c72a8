"""The BIF reader: every CPD equal to pgmpy's reader on every network at hand, and every
malformed input refused with a BifFormatError naming the file and line.

The networks are the files of ``../shared/data/bif`` and the bnlearn networks that pgmpy's
installed package bundles (``pgmpy/utils/example_models/*.bif.gz``), each distinct content
once (pgmpy's parser takes seconds on the largest).
"""

from __future__ import annotations

import gzip
import hashlib
from pathlib import Path

import numpy as np
import pytest

import bayesprog as bp
from bayesprog.errors import BayesProgError, DataError
from bayesprog.interop.bif import (
    MAX_STATES,
    MAX_TABLE_ENTRIES,
    BifFormatError,
    parse_bif,
    read_bif,
)
from tests.bayesprog.oracles import pgmpy_bif_reader
from tests.conftest import SHARED_DATA


def _bundled_dir() -> Path | None:
    try:
        import pgmpy
    except ImportError:  # pragma: no cover
        return None
    d = Path(pgmpy.__file__).parent / "utils" / "example_models"
    return d if d.is_dir() else None


def _networks() -> list[tuple[str, Path]]:
    """(name, path) of every distinct network at hand, shared files first."""
    found, seen = [], set()
    candidates = sorted((SHARED_DATA / "bif").glob("*.bif")) if (SHARED_DATA / "bif").is_dir() \
        else []
    bundled = _bundled_dir()
    if bundled is not None:
        candidates += sorted(bundled.glob("*.bif.gz"))
    for path in candidates:
        raw = path.read_bytes()
        digest = hashlib.sha256(gzip.decompress(raw) if path.suffix == ".gz" else raw).digest()
        if digest in seen:
            continue
        seen.add(digest)
        found.append((path.name.split(".")[0], path))
    return found


NETWORKS = _networks()


def _param(name: str, path: Path):
    return pytest.param(path, id=name)


def test_networks_are_at_hand() -> None:
    if not NETWORKS:
        pytest.skip("neither ../shared/data/bif nor pgmpy's bundled networks are present")
    assert len(NETWORKS) >= 11


@pytest.mark.parametrize("path", [_param(n, p) for n, p in NETWORKS])
def test_every_cpd_equals_pgmpy_reader(path: Path) -> None:
    program = read_bif(path)
    reader = pgmpy_bif_reader(str(path))
    assert [v.name for v in program.variables] == list(reader.variable_names)
    for v in program.variables:
        assert list(v.values) == list(reader.variable_states[v.name]), v.name
    assert len(program.terms) == len(reader.variable_cpds)
    for term in program.terms:
        (child,) = term.left
        assert list(term.given) == list(reader.variable_parents[child]), child
        ours = np.asarray(term.form.probs)
        theirs = np.asarray(reader.variable_cpds[child], dtype=float)
        # The same decimal strings read by two parsers: equal to the last bit.
        np.testing.assert_array_equal(ours.reshape(theirs.shape), theirs, err_msg=child)


def test_read_bif_reads_gzip_and_names_the_program() -> None:
    bundled = _bundled_dir()
    if bundled is None or not (bundled / "asia.bif.gz").exists():
        pytest.skip("pgmpy's bundled asia.bif.gz is absent")
    program = read_bif(bundled / "asia.bif.gz")
    assert program.name == "asia"
    assert bp.read_bif(bundled / "asia.bif.gz", name="A").name == "A"


# -- malformed input ------------------------------------------------------------------------

GOOD = """network test {
}
variable A {
  type discrete [ 2 ] { yes, no };
}
variable B {
  type discrete [ 3 ] { lo, mid, hi };
}
probability ( A ) {
  table 0.3, 0.7;
}
probability ( B | A ) {
  (yes) 0.1, 0.2, 0.7;
  (no) 0.5, 0.25, 0.25;
}
"""


def _refused(text: str | bytes, line: int, match: str) -> BifFormatError:
    with pytest.raises(BifFormatError, match=match) as info:
        parse_bif(text, "net.bif")
    assert isinstance(info.value, DataError) and isinstance(info.value, BayesProgError)
    assert str(info.value).startswith(f"net.bif:{line}: "), str(info.value)
    return info.value


def test_good_text_parses() -> None:
    net = parse_bif(GOOD, "net.bif")
    assert [v.name for v in net.variables] == ["A", "B"]
    np.testing.assert_array_equal(net.tables["B"], [[0.1, 0.5], [0.2, 0.25], [0.7, 0.25]])


def test_comments_quotes_and_default_rows() -> None:
    text = GOOD.replace("variable A {", '/* a\n comment */ variable "A" { // the first')
    text = text.replace("  (no) 0.5, 0.25, 0.25;", "  default 0.5, 0.25, 0.25;")
    net = parse_bif(text, "net.bif")
    np.testing.assert_array_equal(net.tables["B"][:, 1], [0.5, 0.25, 0.25])


def test_non_utf8_bytes_name_the_line() -> None:
    data = GOOD.encode().replace(b"{ lo, mid", b"{ l\xff, mid")
    _refused(data, 7, r"byte 0xff at column \d+ is not UTF-8")


def test_undeclared_variable_in_a_probability_block() -> None:
    _refused(GOOD + "probability ( Ghost ) { table 0.5, 0.5; }\n", 16,
             "variable Ghost is not declared")
    _refused(GOOD.replace("( B | A )", "( B | Ghost )"), 12, "variable Ghost is not declared")


@pytest.mark.parametrize("text", ["", "   \n\n", "hello world\nthis is not BIF\n"])
def test_empty_file_or_plain_text_is_refused(text: str) -> None:
    with pytest.raises(BifFormatError, match=r"net\.bif:1: "):
        parse_bif(text, "net.bif")


def test_wrong_table_sizes() -> None:
    _refused(GOOD.replace("table 0.3, 0.7;", "table 0.3, 0.2, 0.5;"), 10,
             r"the table of P\(A\) has 3 numbers, expected 2")
    _refused(GOOD.replace("(yes) 0.1, 0.2, 0.7;", "(yes) 0.3, 0.7;"), 13,
             r"the row \(yes\) of P\(B \| A\) has 2 numbers, expected 3")
    _refused(GOOD.replace("  (no) 0.5, 0.25, 0.25;\n", ""), 12,
             r"gives no probabilities for \(no\)")
    _refused(GOOD.replace("(no) 0.5", "(yes) 0.5"), 14, r"a second row for \(yes\)")
    _refused(GOOD.replace("(no) 0.5", "(maybe) 0.5"), 14, "'maybe' is not a state of A")
    _refused(GOOD.replace("[ 3 ]", "[ 4 ]"), 7, r"declares \[4\] states but lists 3")


def test_rows_not_summing_to_one() -> None:
    _refused(GOOD.replace("(no) 0.5, 0.25, 0.25;", "(no) 0.5, 0.25, 0.5;"), 14,
             r"P\(B \| A\) for \(no\) sum to 1.25, not 1")
    _refused(GOOD.replace("table 0.3, 0.7;", "table 0.3, 0.6;"), 10, r"P\(A\) sum to 0.9")


@pytest.mark.parametrize(
    ("number", "what"),
    [("nan", "not finite"), ("inf", "not finite"), ("1e999", "not finite"),
     ("-0.3", "negative"), ("0.3x", "not a number"), ("1_0", "not a number"),
     ("0.\u0663", "not a number")],  # an Arabic-Indic digit: float() reads it, BIF does not
)
def test_non_finite_negative_or_malformed_numbers(number: str, what: str) -> None:
    _refused(GOOD.replace("table 0.3, 0.7;", f"table {number}, 0.7;"), 10, what)


def test_absurd_sizes_name_their_bound() -> None:
    err = _refused(GOOD.replace("[ 2 ] { yes, no }", "[ 1000000000 ] { yes, no }"), 4,
                   "MAX_STATES")
    assert f"{MAX_STATES:,}" in str(err)
    err = _refused(GOOD.replace("[ 2 ]", f"[ {'9' * 5000} ]"), 4, "a 5000-digit number of states")
    _refused(GOOD.replace("[ 2 ]", "[ \u0662 ]"), 4, "not a non-negative integer")
    states = ", ".join(f"s{i}" for i in range(5000))
    parents = "".join(f"variable P{i} {{\n  type discrete [ 5000 ] {{ {states} }};\n}}\n"
                      for i in range(3))
    block = "probability ( P0 | P1, P2 ) {\n  table 1;\n}\n"
    err = _refused(parents + block, 10, "MAX_TABLE_ENTRIES")
    assert f"{MAX_TABLE_ENTRIES:,}" in str(err)


def test_structural_errors() -> None:
    _refused(GOOD + "variable A {\n  type discrete [ 1 ] { x };\n}\n", 16,
             "variable A is declared twice")
    _refused(GOOD + "probability ( A ) {\n  table 0.5, 0.5;\n}\n", 16,
             "a second probability block for A")
    _refused(GOOD.replace("probability ( A ) {\n  table 0.3, 0.7;\n}\n", ""), 3,
             "variable A has no probability block")
    cyclic = GOOD.replace("probability ( A ) {\n  table 0.3, 0.7;\n}",
                          "probability ( A | B ) {\n  (lo) 0.3, 0.7;\n  (mid) 0.3, 0.7;\n"
                          "  (hi) 0.3, 0.7;\n}")
    _refused(cyclic, 9, "cycle")
    _refused(GOOD.replace("type discrete", "type continuous"), 4, "in variable A: expected")
    _refused(GOOD.replace("table 0.3, 0.7;", "table 0.3, 0.7"), 10, "missing ';'")
    _refused(GOOD.replace("(yes) 0.1", "yes 0.1"), 13, "expected 'table', 'default'")


def test_read_bif_names_the_file(tmp_path: Path) -> None:
    path = tmp_path / "broken.bif"
    path.write_text(GOOD.replace("table 0.3, 0.7;", "table 0.3, 0.6;"))
    with pytest.raises(BifFormatError, match=rf"{path}:10: "):
        bp.read_bif(path)
    path.write_bytes(gzip.compress(b"not bif"))
    with pytest.raises(BifFormatError, match=rf"{path}:1: "):
        bp.read_bif(path)
