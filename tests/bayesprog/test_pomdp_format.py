"""The ``.pomdp`` reader: the real files, every form of the format, every error."""

from __future__ import annotations

import re

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from bayesprog.errors import BayesProgError
from bayesprog.pomdp_format import Pomdp, PomdpFormatError, parse_pomdp, read_pomdp
from tests.conftest import shared_path

FILES = ["hallway", "hallway2", "mini-hall2", "tiger-grid", "4x3.95", "mit", "cit", "sunysb",
         "pentagon", "fourth", "tiger.95", "shuttle.95", "network"]

# Sizes from ../shared/data/README.md (and the files' own headers for the others).
SIZES = {"hallway": (60, 5, 21), "hallway2": (92, 5, 17), "mit": (204, 4, 28),
         "cit": (284, 4, 28), "sunysb": (300, 4, 28), "pentagon": (212, 4, 28),
         "fourth": (1052, 4, 28), "tiger.95": (2, 3, 2), "4x3.95": (11, 4, 6),
         "shuttle.95": (8, 3, 5), "network": (7, 4, 2), "mini-hall2": (13, 3, 9),
         "tiger-grid": (36, 5, 17)}


@pytest.fixture(scope="module")
def problems() -> dict[str, Pomdp]:
    return {name: read_pomdp(shared_path(f"pomdp/{name}.pomdp")) for name in FILES}


def test_every_shared_file_parses_with_stochastic_rows(problems):
    for name, p in problems.items():
        S, A, Z = SIZES[name]
        assert (p.num_states, p.num_actions, p.num_observations) == (S, A, Z), name
        assert p.T.shape == (A, S, S) and p.O.shape == (A, S, Z), name
        assert np.all(np.abs(p.T.sum(axis=2) - 1) <= 5e-6), name
        assert np.all(np.abs(p.O.sum(axis=2) - 1) <= 5e-6), name
        assert abs(p.start.sum() - 1) <= 5e-6 and np.all(p.start >= 0), name
        assert np.broadcast_shapes(p.R.shape, (A, S, S, Z)) == (A, S, S, Z), name
        assert not p.T.flags.writeable and not p.R.flags.writeable, name


def test_tiger_by_hand(problems):
    p = problems["tiger.95"]
    assert p.states == ("tiger-left", "tiger-right")
    assert p.actions == ("listen", "open-left", "open-right")
    assert p.observations == ("tiger-left", "tiger-right")
    assert p.discount == 0.95 and p.values == "reward"
    np.testing.assert_array_equal(p.start, [0.5, 0.5])
    np.testing.assert_array_equal(p.T[0], np.eye(2))
    np.testing.assert_array_equal(p.T[1:], np.full((2, 2, 2), 0.5))
    np.testing.assert_array_equal(p.O[0], [[0.85, 0.15], [0.15, 0.85]])
    np.testing.assert_array_equal(p.O[1:], np.full((2, 2, 2), 0.5))
    R = np.broadcast_to(p.R, (3, 2, 2, 2))
    np.testing.assert_array_equal(R[0], -1)
    np.testing.assert_array_equal(R[1, 0], -100)
    np.testing.assert_array_equal(R[1, 1], 10)
    np.testing.assert_array_equal(R[2, 0], 10)
    np.testing.assert_array_equal(R[2, 1], -100)
    np.testing.assert_array_equal(p.expected_reward(), [[-1, -1], [-100, 10], [10, -100]])


def test_4x3_network_and_shuttle_entries_by_hand(problems):
    p = problems["4x3.95"]
    np.testing.assert_array_equal(p.start[[0, 3, 6, 7]], [0.111111, 0.0, 0.0, 0.111112])
    np.testing.assert_array_equal(p.T[0, 1], [0.1, 0.8, 0.1] + [0.0] * 8)   # T: n, row 1
    np.testing.assert_array_equal(p.O[2, 4], [0, 0, 0, 1, 0, 0])            # O: * row 4
    assert p.R.shape == (1, 11, 1, 1) and p.R[0, 3, 0, 0] == 1.0 and p.R[0, 6, 0, 0] == -1.0
    n = problems["network"]
    np.testing.assert_array_equal(n.start, np.full(7, 1 / 7))                # no start: uniform
    assert n.T[0, 0, 1] == 0.3 and n.T[3, 4, 0] == 1.0                       # T: reboot : * : s000
    assert n.O[2, 3, 1] == 0.1 and n.O[2, 3, 0] == 0.9                       # O: * : s060
    s = problems["shuttle.95"]
    np.testing.assert_array_equal(s.start, np.eye(8)[7])
    assert s.actions == ("TurnAround", "GoForward", "Backup") and s.observations[0] == "0"


def _independent_entries(text: str, p: Pomdp):
    """A second, line-based reading of the one-entry lines ``T: a : s : s' p`` and
    ``O: a : s' : o p`` (all the large maps use only these), as the oracle."""
    names = {"a": list(p.actions), "s": list(p.states), "o": list(p.observations)}

    def index(token, kind):
        if token == "*":
            return slice(None)
        return int(token) if token.isdigit() else names[kind].index(token)

    T, O = np.zeros(p.T.shape), np.zeros(p.O.shape)
    entry = re.compile(r"^\s*([TO])\s*:\s*(\S+)\s*:\s*(\S+)\s*:\s*(\S+)\s+(\S+)\s*$")
    for line in text.splitlines():
        m = entry.match(line.split("#")[0])
        if m:
            key, x, y, z, value = m.groups()
            if key == "T":
                T[index(x, "a"), index(y, "s"), index(z, "s")] = float(value)
            else:
                O[index(x, "a"), index(y, "s"), index(z, "o")] = float(value)
    return T, O


@pytest.mark.parametrize("name", ["mit", "sunysb", "cit", "pentagon"])
def test_large_maps_equal_an_independent_line_reader(problems, name):
    text = shared_path(f"pomdp/{name}.pomdp").read_text()
    T, O = _independent_entries(text, problems[name])
    np.testing.assert_array_equal(problems[name].T, T)
    np.testing.assert_array_equal(problems[name].O, O)


# --------------------------------------------------------------------------- forms

FORMS = """\
# every form of the format, comments anywhere
discount: 0.9   values: cost
states: a b c   # three states
actions: 2
observations: x y
start include: a c
T: 0 identity
T: 1 uniform
T: 1 : b
0.2 0.3 0.5
T: * : c : a 1.0
T: * : c : b 0.0
T: * : c : c 0.0
O: * uniform
O: 0 : a : x 1.0
O: 0 : a : y 0.0
O: 1
1.0 0.0
0.0 1.0
0.5 0.5
R: * : * : * : * 1.5
R: 1 : b
1 2
3 4
5 6
R: 0 : a : c
7 8
R: 0 : c : b : y -2
"""


def test_every_form_of_the_format():
    p = parse_pomdp(FORMS)
    assert p.values == "cost" and p.discount == 0.9 and p.actions == ("0", "1")
    np.testing.assert_array_equal(p.start, [0.5, 0, 0.5])
    np.testing.assert_allclose(p.T[0], [[1, 0, 0], [0, 1, 0], [1, 0, 0]])
    np.testing.assert_allclose(p.T[1], [[1 / 3] * 3, [0.2, 0.3, 0.5], [1, 0, 0]])
    np.testing.assert_allclose(p.O[0], [[1, 0], [0.5, 0.5], [0.5, 0.5]])
    np.testing.assert_allclose(p.O[1], [[1, 0], [0, 1], [0.5, 0.5]])
    R = np.broadcast_to(p.R, (2, 3, 3, 2))
    np.testing.assert_array_equal(R[1, 1], [[1, 2], [3, 4], [5, 6]])
    np.testing.assert_array_equal(R[0, 0, 2], [7, 8])
    assert R[0, 2, 1, 1] == -2 and R[0, 2, 1, 0] == 1.5 and R[1, 0, 0, 0] == 1.5
    # expected_reward against the definition Σ_{s', o} T O R
    expected = np.einsum("ast,atu,astu->as", p.T, p.O, R)
    np.testing.assert_allclose(p.expected_reward(), expected)


HEADER = "discount: 0.5\nvalues: reward\nstates: a b\nactions: go\nobservations: x y\n"
BODY = "T: go identity\nO: go uniform\n"


@pytest.mark.parametrize(
    ("start", "expected"),
    [("start: uniform", [0.5, 0.5]), ("start: b", [0, 1]), ("start: 1", [0, 1]),
     ("start: 0.25 0.75", [0.25, 0.75]), ("start exclude: a", [0, 1]), ("", [0.5, 0.5])],
)
def test_start_forms(start, expected):
    p = parse_pomdp(HEADER + start + "\n" + BODY)
    np.testing.assert_array_equal(p.start, expected)


def test_later_entries_override_earlier_ones():
    p = parse_pomdp(HEADER + "T: go uniform\nT: go : a : a 1.0\nT: go : a : b 0.0\n"
                    "O: go uniform\nO: * : b\n0.0 1.0\n")
    np.testing.assert_array_equal(p.T[0], [[1, 0], [0.5, 0.5]])
    np.testing.assert_array_equal(p.O[0], [[0.5, 0.5], [0, 1]])


def _write(T, O, start, forms):
    """A ``.pomdp`` text of the arrays, each action written in the form ``forms[a]``."""
    T, O, start = T.tolist(), O.tolist(), start.tolist()  # repr of a float is exact
    A, S, Z = len(T), len(T[0]), len(O[0][0])
    lines = [f"discount: 0.95\nvalues: reward\nstates: {S}\nactions: {A}\nobservations: {Z}",
             "start: " + " ".join(repr(x) for x in start)]
    for a in range(A):
        for key, M, n in (("T", T[a], S), ("O", O[a], Z)):
            if forms[a] == "matrix":
                lines.append(f"{key}: {a}\n" + "\n".join(" ".join(map(repr, r)) for r in M))
            elif forms[a] == "row":
                lines += [f"{key}: {a} : {s}\n" + " ".join(map(repr, M[s])) for s in range(S)]
            else:
                lines += [f"{key} : {a} : {s} : {j} {M[s][j]!r}" for s in range(S)
                          for j in range(n)]
    return "\n".join(lines) + "\n"


@st.composite
def random_pomdps(draw):
    S, A, Z = draw(st.integers(1, 4)), draw(st.integers(1, 3)), draw(st.integers(1, 3))
    seed = draw(st.integers(0, 2**32 - 1))
    rng = np.random.default_rng(seed)
    T = rng.dirichlet(np.ones(S), size=(A, S))
    O = rng.dirichlet(np.ones(Z), size=(A, S))
    start = rng.dirichlet(np.ones(S))
    forms = draw(st.lists(st.sampled_from(["matrix", "row", "entry"]), min_size=A, max_size=A))
    return T, O, start, forms


@settings(max_examples=40, deadline=None)
@given(random_pomdps())
def test_write_then_read_is_the_identity(problem):
    T, O, start, forms = problem
    p = parse_pomdp(_write(T, O, start, forms))
    np.testing.assert_array_equal(p.T, T)
    np.testing.assert_array_equal(p.O, O)
    np.testing.assert_array_equal(p.start, start)


def test_reads_what_pomdp_py_writes(tmp_path, problems):
    """pomdp_py's own writer (spaces before colons, one entry per line) as an oracle."""
    import pomdp_py
    from pomdp_py.utils.interfaces.conversion import to_pomdp_file

    p = problems["network"]
    r = p.expected_reward()
    s_ix = {n: i for i, n in enumerate(p.states)}
    a_ix = {n: i for i, n in enumerate(p.actions)}
    o_ix = {n: i for i, n in enumerate(p.observations)}

    class Transition(pomdp_py.TransitionModel):
        def probability(self, next_state, state, action):
            return float(p.T[a_ix[action], s_ix[state], s_ix[next_state]])

    class Observation(pomdp_py.ObservationModel):
        def probability(self, observation, next_state, action):
            return float(p.O[a_ix[action], s_ix[next_state], o_ix[observation]])

    class Reward(pomdp_py.RewardModel):
        def sample(self, state, action, next_state):
            return float(r[a_ix[action], s_ix[state]])

    class Policy(pomdp_py.RolloutPolicy):
        def rollout(self, state, history=None):
            return p.actions[0]

    class Agent(pomdp_py.Agent):
        all_states = p.states
        all_actions = p.actions
        all_observations = p.observations

    belief = pomdp_py.Histogram({s: float(x) for s, x in zip(p.states, p.start, strict=True)})
    agent = Agent(belief, Policy(), Transition(), Observation(), Reward())
    path = tmp_path / "network.pomdp"
    to_pomdp_file(agent, str(path), discount_factor=0.95)
    q = read_pomdp(path)
    assert (q.states, q.actions, q.observations) == (p.states, p.actions, p.observations)
    # pomdp_py renormalises each T row before writing it with 9 decimals.
    np.testing.assert_allclose(q.T, p.T / p.T.sum(axis=2, keepdims=True), atol=1e-9)
    np.testing.assert_allclose(q.O, p.O, atol=1e-9)
    np.testing.assert_allclose(q.start, p.start, atol=1e-9)
    np.testing.assert_allclose(q.expected_reward(), r, atol=1e-9)


def test_integer_name_lists_are_indices():
    p = parse_pomdp(HEADER.replace("states: a b", "states: 0 1") + BODY)
    assert p.states == ("0", "1")
    assert "cannot begin with a digit" in _error(HEADER.replace("states: a b", "states: 1 0")
                                                 + BODY)


# --------------------------------------------------------------------------- errors


def _error(text: str) -> str:
    with pytest.raises(PomdpFormatError) as info:
        parse_pomdp(text, source="bad.pomdp")
    assert isinstance(info.value, BayesProgError)
    return str(info.value)


def test_unknown_state_name():
    message = _error(HEADER + "T: go : a : c 1.0\n" + BODY)
    assert "bad.pomdp, line 6" in message and "unknown state 'c'" in message


def test_unknown_action_and_out_of_range_index():
    assert "line 6: unknown action 'run'" in _error(HEADER + "T: run identity\n" + BODY)
    message = _error(HEADER + BODY + "O: go : 2 : x 1.0\n")
    assert "line 8" in message and "state index 2 is out of range" in message


def test_row_that_does_not_sum_to_one():
    message = _error(HEADER + "T: go\n1.0 0.0\n0.5 0.4\nO: go uniform\n")
    assert "line 6" in message and "T['go', s='b', :] sums to 0.9" in message
    # Within the tolerance (5e-6 rounding of the pomdp.org files) is accepted...
    p = parse_pomdp(HEADER + "T: go\n1.0 0.0\n0.5 0.499995\nO: go uniform\n")
    assert p.T[0, 1, 1] == 0.499995
    # ...and the tolerance is a parameter.
    with pytest.raises(PomdpFormatError, match="tolerance 1e-07"):
        parse_pomdp(HEADER + "T: go\n1.0 0.0\n0.5 0.499995\nO: go uniform\n", tolerance=1e-7)
    message = _error(HEADER + "T: go identity\nO: go : a\n0.5 0.6\nO: go : b\n1.0 0.0\n")
    assert "line 7" in message and "observation row O['go', s'='a', :] sums to 1.1" in message
    assert "line 6" in _error(HEADER.replace("states: a b", "states: a b") +
                              "start: 0.5 0.6\n" + BODY)


def test_row_never_given():
    message = _error(HEADER + "T: go : a\n1.0 0.0\nO: go uniform\n")
    assert "no entry sets this row" in message and "T['go', s='b', :] sums to 0" in message


@pytest.mark.parametrize(
    ("text", "missing"),
    [(HEADER.replace("states: a b\n", ""), "states"),
     (HEADER.replace("discount: 0.5\n", ""), "discount"),
     (HEADER.replace("observations: x y\n", ""), "observations"),
     (HEADER + "O: go uniform\n", "no 'T:' entry"),
     (HEADER + "T: go identity\n", "no 'O:' entry")],
)
def test_missing_section(text, missing):
    message = _error(text)
    assert "missing section" in message and missing in message


def test_wrong_number_of_entries():
    message = _error(HEADER + "T: go\n1.0 0.0\n0.0\nO: go uniform\n")
    assert "line 6" in message and "expected 4, found 3 before 'O' on line 9" in message
    message = _error(HEADER + "T: go identity\nO: go : a\n1.0 0.0 0.0\n")
    assert "line 7" in message and "the O row: expected 2, found 3" in message
    message = _error(HEADER + "T: go : a : b 0.5 0.5\n" + BODY)
    assert "line 6" in message and "the T entry: expected 1, found 2" in message
    message = _error(HEADER + "start: 0.2 0.3 0.5\n" + BODY)
    assert "line 6" in message and "expected 2 probabilities" in message
    message = _error(HEADER + BODY + "R: go : a\n1 2 3\n")
    assert "line 8" in message
    assert "the R matrix: expected 4, found 3 before the end of the file" in message


def test_bad_values():
    assert "line 6: expected a number in the T entry, found 'half'" in _error(
        HEADER + "T: go : a : a half\n" + BODY)
    # float() reads these; the format does not
    for token in ("1_0", "\u0661.0", "0.\u0665"):
        assert f"expected a number in the T entry, found {token!r}" in _error(
            HEADER + f"T: go : a : a {token}\n" + BODY)
    assert "expected a probability in [0, 1]" in _error(HEADER + "T: go : a : a 1.5\n" + BODY)
    assert "line 2: 'values:' expects 'reward' or 'cost'" in _error(
        HEADER.replace("values: reward", "values: utility") + BODY)
    assert "line 1: expected a discount in [0, 1]" in _error(
        HEADER.replace("0.5", "1.5") + BODY)
    assert "duplicate name 'a'" in _error(HEADER.replace("states: a b", "states: a a") + BODY)
    assert "cannot begin with a digit" in _error(HEADER.replace("states: a b", "states: a 2b")
                                                 + BODY)
    assert "line 6: unknown section 'Q:'" in _error(HEADER + "Q: go identity\n" + BODY)
    assert "line 7: unexpected 'Q' after the T matrix" in _error(
        HEADER + "T: go identity\nQ: go identity\nO: go uniform\n")
    assert "'discount:' must come in the preamble" in _error(HEADER + BODY + "discount: 0.9\n")
    assert "expected ':' after 'the action of an R entry'" in _error(HEADER + BODY + "R: go 1\n")


def test_read_errors_name_the_file(tmp_path):
    path = tmp_path / "binary.pomdp"
    path.write_bytes(b"\xff\xfe\x00")
    with pytest.raises(PomdpFormatError, match=r"binary\.pomdp: not a UTF-8 text file"):
        read_pomdp(path)
    path = tmp_path / "short.pomdp"
    path.write_text(HEADER + "T: go : a : c 1.0\n")
    with pytest.raises(PomdpFormatError, match=r"short\.pomdp, line 6: unknown state 'c'"):
        read_pomdp(path)


# --------------------------------------------------------------------------- bounds (issue 15)


@pytest.mark.parametrize(
    ("line", "fragment"),
    [
        # built 10**20 names and never returned
        ("states: 99999999999999999999", "'states: 99999999999999999999' is above the limit "
                                         "of 20,000 states (MAX_STATES)"),
        # asked for 74.5 GiB
        ("states: 100000", "'states: 100000' is above the limit of 20,000 states"),
        # Python's own ValueError from int() (more than 4,300 digits)
        ("states: " + "9" * 5000, "'states: a 5000-digit number' is above the limit"),
        ("actions: 10001", "above the limit of 10,000 actions (MAX_ACTIONS)"),
        ("observations: 20001", "above the limit of 20,000 observations (MAX_OBSERVATIONS)"),
    ],
)
def test_counts_beyond_the_stated_bounds_are_refused(line, fragment):
    key = line.split(":")[0]
    text = re.sub(rf"^{key}: .*$", line, HEADER, flags=re.M) + BODY
    message = _error(text)
    assert fragment in message, message
    assert "bad.pomdp, line" in message


def test_arrays_beyond_the_stated_bound_are_refused_before_allocation():
    text = HEADER.replace("states: a b", "states: 4000").replace("actions: go", "actions: 5")
    message = _error(text + "T: * uniform\nO: * uniform\n")
    assert "line 3: 5 actions, 4000 states and 2 observations make 80,000,000 numbers in T, " \
        "above the limit of 67,108,864 (MAX_ARRAY_ENTRIES)" in message
    # an R entry that distinguishes every axis of a large problem
    text = HEADER.replace("states: a b", "states: 1500").replace("observations: x y",
                                                                 "observations: 40")
    message = _error(text + "T: go uniform\nO: go uniform\nR: 0 : 1 : 2 : 3 1.0\n")
    assert "line 8: this R entry makes R distinguish 1 x 1500 x 1500 x 40 cases" in message
    assert "MAX_ARRAY_ENTRIES" in message


def test_huge_indices_are_out_of_range_not_python_errors():
    message = _error(HEADER + "T: go : " + "9" * 5000 + " : a 1.0\n" + BODY)
    assert "line 6: state index a 5000-digit number is out of range" in message
    message = _error(HEADER + "T: go : 0007 : a 1.0\n" + BODY)
    assert "state index 7 is out of range" in message


def test_start_star_is_not_a_belief():
    message = _error(HEADER + "start: *\n" + BODY)
    assert "line 6: 'start: *' names no state" in message


def test_the_tolerance_is_checked():
    with pytest.raises(PomdpFormatError, match=r"tolerance must lie in \[0, 1\)"):
        parse_pomdp(HEADER + BODY, tolerance=float("nan"))


def test_errors_carry_the_file_and_line(tmp_path):
    path = tmp_path / "latin1.pomdp"
    path.write_bytes((HEADER + BODY).encode() + b"# caf\xe9\n")
    with pytest.raises(PomdpFormatError) as info:
        read_pomdp(path)
    assert info.value.source == str(path) and info.value.line == 8
    assert "not a UTF-8 text file (line 8: invalid continuation byte" in str(info.value)
    with pytest.raises(PomdpFormatError) as info:
        parse_pomdp(HEADER + "T: go : a : c 1.0\n" + BODY, source="x.pomdp")
    assert (info.value.source, info.value.line) == ("x.pomdp", 6)
