"""Property tests: every parser either accepts a mutated real file (and the result passes
its checks) or raises the project's typed error naming the file, within a hang bound.

The mutations and checks are in :mod:`tests.fuzz.corpus`; ``benchmarks/fuzz_parsers.py``
runs the same targets on 10,000 inputs each, in worker processes.
"""

from __future__ import annotations

import signal
from contextlib import contextmanager
from pathlib import Path

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from bayesprog.errors import BayesProgError
from tests.fuzz.corpus import KINDS, TARGETS, MissingData, Seed

#: generous bound on one parse of a small mutated file (seconds); a hang, not a timing
HANG_BOUND_S = 10

OPS = st.lists(
    st.tuples(
        st.sampled_from(KINDS),
        st.floats(0.0, 1.0, exclude_max=True, allow_nan=False),
        st.integers(0, 10**6),
    ),
    min_size=1,
    max_size=4,
)

FUZZ = settings(
    max_examples=120,
    deadline=None,
    derandomize=True,
    database=None,
    suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large],
)


class Hang(BaseException):
    """A parse ran past HANG_BOUND_S (BaseException: no parser may swallow it)."""


@contextmanager
def hang_bound(seconds: float):
    def alarm(signum, frame):
        raise Hang(f"the parser ran for more than {seconds} s")

    previous = signal.signal(signal.SIGALRM, alarm)
    signal.setitimer(signal.ITIMER_REAL, seconds)
    try:
        yield
    finally:
        signal.setitimer(signal.ITIMER_REAL, 0)
        signal.signal(signal.SIGALRM, previous)


def _seeds(name: str) -> tuple[Seed, ...]:
    try:
        return TARGETS[name].seeds()
    except MissingData as missing:
        pytest.skip(str(missing))


@pytest.fixture(scope="module")
def folder(tmp_path_factory) -> Path:
    return tmp_path_factory.mktemp("fuzz")


def _exercise(name: str, data, folder: Path) -> None:
    target = TARGETS[name]
    seeds = _seeds(name)
    seed = data.draw(st.sampled_from(seeds), label="seed")
    ops = data.draw(OPS, label="ops")
    path = folder / f"input{target.suffix}"
    path.write_bytes(seed.make(ops))
    try:
        with hang_bound(HANG_BOUND_S):
            result = target.read(path)
    except BayesProgError as error:
        assert isinstance(error, target.error()), f"{type(error).__name__}: {error}"
        if target.names_file:
            assert path.name in str(error), f"the error does not name the file: {error}"
        return
    target.check(result)  # accepted: the result must validate


PARSERS = ["read_pomdp", "carmen", "world", "map", "Fingerprint.from_string"]


@pytest.mark.parametrize("name", PARSERS)
@FUZZ
@given(data=st.data())
def test_mutated_inputs_are_accepted_valid_or_refused_typed(name, data, folder):
    _exercise(name, data, folder)


@pytest.mark.parametrize("name", PARSERS)
def test_unmutated_seeds_are_accepted_and_valid(name, folder):
    target = TARGETS[name]
    for seed in _seeds(name):
        path = folder / f"seed{target.suffix}"
        path.write_bytes(seed.make([]))
        target.check(target.read(path))


PATHOLOGICAL = {
    "unterminated escaped quotes": b'"\\' * 200_000,
    "quotes and brackets": b'["' * 200_000,
    "backslashes": b"\\" * 400_000 + b'"',
    "surrogate escapes": b'["' + b"\\ud800" * 100_000 + b'"]',
    "deep arrays": b"[" * 1_000_000,
    "deep objects": b'{"a":' * 300_000,
    "long integer": b"[" + b"7" * 1_000_000 + b"]",
    "long float": b"[0." + b"7" * 1_000_000 + b"e99999]",
    "many keys": b"{" + b",".join(b'"k%d": 1' % i for i in range(100_000)) + b',"k0": 2}',
}


@pytest.mark.parametrize("name", ["world", "map"])
@pytest.mark.parametrize("case", list(PATHOLOGICAL))
def test_pathological_json_is_refused_within_the_hang_bound(name, case, folder):
    target = TARGETS[name]
    path = folder / f"pathological{target.suffix}"
    path.write_bytes(PATHOLOGICAL[case])
    with hang_bound(HANG_BOUND_S), pytest.raises(target.error()) as err:
        target.read(path)
    assert path.name in str(err.value)


PATHOLOGICAL_TEXT = {
    "read_pomdp": {
        "huge count": b"discount: 0.9\nstates: " + b"9" * 1_000_000 + b"\n",
        "many names": b"discount: 0.9\nstates: " + b" ".join(b"s%d" % i for i in range(30_000)),
        "many keywords": b"T: " * 300_000,
        "one long token": b"discount: " + b"x" * 2_000_000,
    },
    "carmen": {
        "long line": b"FLASER 2 " + b"1 " * 3_000_000 + b"\n",
        "line beyond the limit": b"FLASER 2 1 1" + b" " * 5_000_000 + b"\n",
        "many beams": b"FLASER 65536 " + b"1.0 " * 65_536 + b"0 0 0 0 0 0 1\n",
        "zero bytes": b"\x00" * 2_000_000,
    },
}


@pytest.mark.parametrize(
    ("name", "case"), [(n, c) for n, cases in PATHOLOGICAL_TEXT.items() for c in cases]
)
def test_pathological_text_is_handled_within_the_hang_bound(name, case, folder):
    target = TARGETS[name]
    path = folder / f"pathological{target.suffix}"
    path.write_bytes(PATHOLOGICAL_TEXT[name][case])
    try:
        with hang_bound(HANG_BOUND_S):
            result = target.read(path)
    except BayesProgError as error:
        assert isinstance(error, target.error()) and path.name in str(error)
    else:
        target.check(result)
