"""Reader for POMDP problems in A. R. Cassandra's ``.pomdp`` text format.

The format (pomdp-solve's, used by the pomdp.org example collection) is a preamble::

    discount: 0.95
    values: reward            # or cost
    states: 3 | <names...>
    actions: 2 | <names...>
    observations: 2 | <names...>

an optional start belief (``start: <probabilities> | <state> | uniform``,
``start include: <states...>``, ``start exclude: <states...>``) and then, in any order,
transition ``T:``, observation ``O:`` and reward ``R:`` entries in three shapes each::

    T: <a> : <s> : <s'> <p>        O: <a> : <s'> : <o> <p>       R: <a> : <s> : <s'> : <o> <r>
    T: <a> : <s>  <row of |S|>     O: <a> : <s'>  <row of |O|>   R: <a> : <s> : <s'>  <row of |O|>
    T: <a>  <|S|x|S| matrix>       O: <a>  <|S|x|O| matrix>      R: <a> : <s>  <|S|x|O| matrix>

where every ``<a>``, ``<s>``, ``<o>`` is a name, a 0-based index or the wildcard ``*``,
rows and matrices may be ``uniform`` (and ``T`` matrices ``identity``), and a later entry
overrides an earlier one.  ``#`` starts a comment.  The reader returns the arrays of the
file unchanged (no renormalisation) after checking that every transition row, every
observation row and the start belief sum to one within ``tolerance``.

Every malformed or oversized input raises :class:`PomdpFormatError` naming the file line.
The reader refuses, before allocating anything, a problem larger than the stated bounds
(:data:`MAX_STATES`, :data:`MAX_ACTIONS`, :data:`MAX_OBSERVATIONS`, and
:data:`MAX_ARRAY_ENTRIES` numbers in any one of the dense arrays T, O and R), and an
integer with more than :data:`MAX_INDEX_DIGITS` digits.  The parser reads the token
stream of :mod:`bayesprog.pomdp_tokens` (each token with its line).
"""

from __future__ import annotations

import math
import os
import re
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from bayesprog.pomdp_tokens import PREAMBLE, SPECS, PomdpFormatError, PomdpTokens, is_number

__all__ = [
    "MAX_ACTIONS",
    "MAX_ARRAY_ENTRIES",
    "MAX_OBSERVATIONS",
    "MAX_STATES",
    "Pomdp",
    "PomdpFormatError",
    "parse_pomdp",
    "read_pomdp",
]

# The pomdp.org files round their probabilities to 6 decimals: rows sum to 1 within 5e-6.
DEFAULT_TOLERANCE = 1e-5

_INTEGER = re.compile(r"[0-9]+")

#: upper bound on the number of states of a problem (the pomdp.org maps have up to 1052)
MAX_STATES = 20_000
#: upper bound on the number of actions
MAX_ACTIONS = 10_000
#: upper bound on the number of observations
MAX_OBSERVATIONS = 20_000
#: upper bound on the numbers held by each dense array: T (|A|·|S|²), O (|A|·|S|·|O|) and
#: R as stored (see :class:`Pomdp`); 2**26 float64 numbers are 512 MiB
MAX_ARRAY_ENTRIES = 2**26
#: an index or a count with more digits than this is out of every bound above
MAX_INDEX_DIGITS = 18

_LIMITS = {"states": MAX_STATES, "actions": MAX_ACTIONS, "observations": MAX_OBSERVATIONS}


@dataclass(frozen=True, eq=False)
class Pomdp:
    """A POMDP problem as read from a ``.pomdp`` file (all arrays read-only, float64).

    ``T[a, s, s'] = P(s' | s, a)``, ``O[a, s', o] = P(o | s', a)`` (the observation made
    after arriving in ``s'`` by ``a``), ``R`` the reward (a cost when ``values == "cost"``)
    of the transition ``s -a-> s'`` observing ``o``; ``R`` has shape ``(A, S, S, O)`` except
    that an axis the file never distinguishes (always ``*``) has length 1, so ``R``
    broadcasts against ``(A, S, S, O)`` without storing |A||S|²|O| numbers for the large
    maps.  ``start`` is the initial belief over states (uniform when the file has none).
    Names are the file's mnemonics, or ``"0", "1", ...`` where it gives a count.
    """

    states: tuple[str, ...]
    actions: tuple[str, ...]
    observations: tuple[str, ...]
    T: np.ndarray
    O: np.ndarray
    R: np.ndarray
    discount: float
    values: str
    start: np.ndarray
    source: str = "<string>"

    @property
    def num_states(self) -> int:
        return len(self.states)

    @property
    def num_actions(self) -> int:
        return len(self.actions)

    @property
    def num_observations(self) -> int:
        return len(self.observations)

    def expected_reward(self) -> np.ndarray:
        """``r[a, s] = Σ_{s', o} T[a, s, s'] O[a, s', o] R[a, s, s', o]``, the expected
        immediate reward of doing ``a`` in ``s`` (a cost when ``values == "cost"``)."""
        R = self.R
        if R.shape[2] == 1 and R.shape[3] == 1:
            # Rows of T and O sum to one, but the file's rounding is kept: weigh exactly.
            return R[:, :, 0, 0] * self.T.sum(axis=2)
        if R.shape[3] == 1:
            return np.einsum("ast,ast->as", self.T, np.broadcast_to(R[..., 0], self.T.shape))
        # R[a, s, s', o] weighted by O[a, s', o], summed over o, then by T over s'.
        r_sp = np.einsum("atu,astu->ast", self.O, R)
        return np.einsum("ast,ast->as", self.T, np.broadcast_to(r_sp, self.T.shape))


def read_pomdp(path: str | os.PathLike, *, tolerance: float = DEFAULT_TOLERANCE) -> Pomdp:
    """Read a POMDP problem from a ``.pomdp`` file (Cassandra's format).

    Raises :class:`PomdpFormatError` naming the file line and what was expected.
    """
    path = Path(path)
    data = path.read_bytes()
    try:
        text = data.decode("utf-8")
    except UnicodeDecodeError as err:
        line = data.count(b"\n", 0, err.start) + 1
        raise PomdpFormatError(
            f"{path}: not a UTF-8 text file (line {line}: {err.reason} at byte {err.start})",
            source=str(path),
            line=line,
        ) from None
    return parse_pomdp(text, source=str(path), tolerance=tolerance)


def parse_pomdp(
    text: str, *, source: str = "<string>", tolerance: float = DEFAULT_TOLERANCE
) -> Pomdp:
    """Parse the text of a ``.pomdp`` file; see :func:`read_pomdp`.

    Args:
        text: the content of the file.
        source: the name used in error messages.
        tolerance: how far from one a row or the start belief may sum.

    Returns:
        The :class:`Pomdp` of the text; raises :class:`PomdpFormatError`.
    """
    if not (isinstance(tolerance, int | float) and 0.0 <= tolerance < 1.0):
        raise PomdpFormatError(f"{source}: tolerance must lie in [0, 1), got {tolerance!r}",
                               source=source)
    return _Parser(text, source, tolerance).parse()


# --------------------------------------------------------------------------- parser


class _Parser(PomdpTokens):
    """Recursive-descent parser of the whole file over :class:`PomdpTokens`."""

    # ---------------------------------------------------------------- the file

    def parse(self) -> Pomdp:
        header: dict[str, object] = {}
        self.header_pos: dict[str, int] = {}
        while self.at_section() and self.peek() in PREAMBLE:
            self.preamble_entry(header)
        for key in ("discount", "states", "actions", "observations"):
            if key not in header:
                raise self.error(f"missing section '{key}:' (the preamble must define it "
                                 "before any start, T, O or R entry)")
        self.states: tuple[str, ...] = header["states"]  # type: ignore[assignment]
        self.actions: tuple[str, ...] = header["actions"]  # type: ignore[assignment]
        self.observations: tuple[str, ...] = header["observations"]  # type: ignore[assignment]
        nA, nS, nO = len(self.actions), len(self.states), len(self.observations)
        for array, entries in (("T", nA * nS * nS), ("O", nA * nS * nO)):
            if entries > MAX_ARRAY_ENTRIES:
                raise self.error(
                    f"{nA} actions, {nS} states and {nO} observations make {entries:,} numbers "
                    f"in {array}, above the limit of {MAX_ARRAY_ENTRIES:,} (MAX_ARRAY_ENTRIES)",
                    pos=self.header_pos["states"],
                )
        self.index = {
            "state": {name: i for i, name in enumerate(self.states)},
            "action": {name: i for i, name in enumerate(self.actions)},
            "observation": {name: i for i, name in enumerate(self.observations)},
        }
        self.T = np.zeros((nA, nS, nS))
        self.O = np.zeros((nA, nS, nO))
        # The line that last wrote each row, so that a bad row sum names its line.
        self.T_line = np.zeros((nA, nS), dtype=np.int64)
        self.O_line = np.zeros((nA, nS), dtype=np.int64)
        self.rewards: list[tuple[tuple, np.ndarray, int]] = []
        start = None
        while self.pos < len(self.tokens):
            token = self.peek()
            if token == "start" and self.at_section():
                if start is not None:
                    raise self.error("a second start belief; the file may give only one")
                start = self.start_belief()
            elif token in SPECS and self.at_section():
                {"T": self.transition, "O": self.observation, "R": self.reward}[token]()
            elif token in PREAMBLE and self.at_section():
                raise self.error(f"'{token}:' must come in the preamble, before any start, "
                                 "T, O or R entry")
            else:
                raise self.error(f"expected 'T:', 'O:', 'R:' or 'start:', found {token!r}")
        if not self.T_line.any():
            raise self.error("missing section: the file has no 'T:' entry")
        if not self.O_line.any():
            raise self.error("missing section: the file has no 'O:' entry")
        self.check_rows(self.T, self.T_line, "transition", "T")
        self.check_rows(self.O, self.O_line, "observation", "O")
        if start is None:
            start = np.full(nS, 1.0 / nS)
        arrays = {"T": self.T, "O": self.O, "R": self.reward_array(), "start": start}
        for array in arrays.values():
            array.setflags(write=False)
        return Pomdp(
            states=self.states,
            actions=self.actions,
            observations=self.observations,
            discount=header["discount"],  # type: ignore[arg-type]
            values=header.get("values", "reward"),  # type: ignore[arg-type]
            source=self.source,
            **arrays,
        )

    def preamble_entry(self, header: dict[str, object]) -> None:
        key_pos = self.pos
        key = self.next("a preamble keyword")
        self.expect_colon(key)
        if key in header:
            raise self.error(f"'{key}:' is given twice", pos=key_pos)
        self.header_pos[key] = key_pos
        words = self.words_until_section()
        if key == "discount":
            if len(words) != 1:
                raise self.error(f"'discount:' expects one number, found {len(words)} entries",
                                 pos=key_pos)
            value = self.number(words[0][0], "discount", probability=False)
            if not 0.0 <= value <= 1.0:
                raise self.error(f"expected a discount in [0, 1], found {value}", pos=words[0][1])
            header[key] = value
        elif key == "values":
            if [w for w, _ in words] not in (["reward"], ["cost"]):
                raise self.error("'values:' expects 'reward' or 'cost', found "
                                 f"{' '.join(w for w, _ in words)!r}", pos=key_pos)
            header[key] = words[0][0]
        else:
            header[key] = self.names(key, words, key_pos)

    def names(self, key: str, words: list[tuple[str, int]], key_pos: int) -> tuple[str, ...]:
        if not words:
            raise self.error(f"'{key}:' expects a count or a list of names, found nothing",
                             pos=key_pos)
        limit = _LIMITS[key]
        if len(words) == 1 and _INTEGER.fullmatch(words[0][0]):
            digits = words[0][0].lstrip("0") or "0"
            count = int(digits) if len(digits) <= MAX_INDEX_DIGITS else limit + 1
            if count == 0:
                raise self.error(f"'{key}:' needs at least one element", pos=words[0][1])
            if count > limit:
                shown = digits if len(digits) <= 30 else f"a {len(digits)}-digit number"
                raise self.error(f"'{key}: {shown}' is above the limit of {limit:,} {key} "
                                 f"(MAX_{key.upper()})", pos=words[0][1])
            return tuple(str(i) for i in range(count))
        if len(words) > limit:
            raise self.error(f"'{key}:' lists {len(words):,} names, above the limit of "
                             f"{limit:,} {key} (MAX_{key.upper()})", pos=key_pos)
        if [w for w, _ in words] == [str(i) for i in range(len(words))]:
            # "0 1 2 ...": not mnemonics by the grammar, but what pomdp_py writes for
            # integer states; the names then coincide with the indices.
            return tuple(w for w, _ in words)
        seen: set[str] = set()
        for i, (word, pos) in enumerate(words):
            if word == ":":
                unknown = words[i - 1][0] if i else key
                raise self.error(f"unknown section '{unknown}:' (expected 'T:', 'O:', 'R:' "
                                 f"or 'start:' after the preamble)", pos=pos)
            if word[0].isdigit() or word == "*":
                raise self.error(f"a name in '{key}:' cannot begin with a digit or be '*', "
                                 f"found {word!r}", pos=pos)
            if word in seen:
                raise self.error(f"duplicate name {word!r} in '{key}:'", pos=pos)
            seen.add(word)
        return tuple(w for w, _ in words)

    # ---------------------------------------------------------------- elements

    def element(self, kind: str) -> int | slice:
        """A name, 0-based index or ``*`` of ``kind`` (state, action or observation)."""
        pos = self.pos
        token = self.next(f"a {kind}")
        if token == "*":
            return slice(None)
        names = self.index[kind]
        if _INTEGER.fullmatch(token):
            digits = token.lstrip("0") or "0"
            i = int(digits) if len(digits) <= MAX_INDEX_DIGITS else -1
            if not 0 <= i < len(names):
                shown = digits if len(digits) <= 30 else f"a {len(digits)}-digit number"
                raise self.error(f"{kind} index {shown} is out of range (there are "
                                 f"{len(names)} {kind}s, indexed from 0)", pos=pos)
            return i
        if token not in names:
            shown = ", ".join(list(names)[:8]) + (", ..." if len(names) > 8 else "")
            raise self.error(f"unknown {kind} {token!r}; expected one of {shown}, an index "
                             "or '*'", pos=pos)
        return names[token]

    def colon_follows(self) -> bool:
        if self.peek() == ":":
            self.pos += 1
            return True
        return False

    # ---------------------------------------------------------------- start belief

    def start_belief(self) -> np.ndarray:
        key_pos = self.pos
        self.pos += 1
        mode = "start"
        if self.peek() in ("include", "exclude"):
            mode = self.next("include or exclude")
        self.expect_colon(mode)
        nS = len(self.states)
        words = self.words_until_section()
        if mode in ("include", "exclude"):
            chosen = np.zeros(nS, dtype=bool)
            for _, pos in words:
                self.pos = pos
                index = self.element("state")
                chosen[index] = True
            self.pos = words[-1][1] + 1 if words else self.pos
            if mode == "exclude":
                chosen = ~chosen
            if not chosen.any():
                raise self.error(f"'start {mode}:' leaves no start state", pos=key_pos)
            return chosen / chosen.sum()
        if [w for w, _ in words] == ["uniform"]:
            return np.full(nS, 1.0 / nS)
        if len(words) == 1 and (nS > 1 or not is_number(words[0][0])):
            end = self.pos
            self.pos = words[0][1]
            if self.peek() == "*":
                raise self.error("'start: *' names no state; write 'start: uniform' for the "
                                 "uniform belief")
            index = self.element("state")
            self.pos = end
            belief = np.zeros(nS)
            belief[index] = 1.0
            return belief
        if len(words) != nS:
            raise self.error(f"wrong number of entries in the start belief: expected {nS} "
                             f"probabilities (or a state, or 'uniform'), found {len(words)}",
                             pos=key_pos)
        belief = np.array([self.number(w, "the start belief", True) for w, _ in words])
        if abs(belief.sum() - 1.0) > self.tolerance:
            raise self.error(f"the start belief sums to {belief.sum():.9g}, expected 1 "
                             f"(tolerance {self.tolerance:g})", pos=key_pos)
        return belief

    # ---------------------------------------------------------------- T, O, R

    def transition(self) -> None:
        self.entry_pos = self.pos
        line = self.lines[self.pos]
        self.pos += 1
        self.expect_colon("T")
        nS = len(self.states)
        a = self.element("action")
        if not self.colon_follows():
            what = "the T matrix"
            if self.peek() in ("uniform", "identity"):
                form = self.next("uniform or identity")
                self.T[a] = np.full((nS, nS), 1.0 / nS) if form == "uniform" else np.eye(nS)
                self.ensure_section_follows(what)
            else:
                self.T[a] = self.numbers(nS * nS, what, True).reshape(nS, nS)
            self.T_line[a] = line
            return
        s = self.element("state")
        if not self.colon_follows():
            self.T[a, s] = self.row(nS, "the T row")
            self.T_line[a, s] = line
            return
        s2 = self.element("state")
        self.T[a, s, s2] = self.numbers(1, "the T entry", True)[0]
        self.T_line[a, s] = line

    def observation(self) -> None:
        self.entry_pos = self.pos
        line = self.lines[self.pos]
        self.pos += 1
        self.expect_colon("O")
        nS, nO = len(self.states), len(self.observations)
        a = self.element("action")
        if not self.colon_follows():
            if self.peek() == "uniform":
                self.pos += 1
                self.ensure_section_follows("the O matrix")
                self.O[a] = np.full((nS, nO), 1.0 / nO)
            else:
                self.O[a] = self.numbers(nS * nO, "the O matrix", True).reshape(nS, nO)
            self.O_line[a] = line
            return
        s2 = self.element("state")
        if not self.colon_follows():
            self.O[a, s2] = self.row(nO, "the O row")
            self.O_line[a, s2] = line
            return
        o = self.element("observation")
        self.O[a, s2, o] = self.numbers(1, "the O entry", True)[0]
        self.O_line[a, s2] = line

    def reward(self) -> None:
        self.entry_pos = self.pos
        self.reward_line = self.lines[self.pos]
        self.pos += 1
        self.expect_colon("R")
        nS, nO = len(self.states), len(self.observations)
        a = self.element("action")
        self.expect_colon("the action of an R entry")
        s = self.element("state")
        if not self.colon_follows():
            values = self.numbers(nS * nO, "the R matrix", False).reshape(nS, nO)
            self.rewards.append(((a, s, slice(None), slice(None)), values, self.reward_line))
            return
        s2 = self.element("state")
        if not self.colon_follows():
            row = self.numbers(nO, "the R row", False)
            self.rewards.append(((a, s, s2, slice(None)), row, self.reward_line))
            return
        o = self.element("observation")
        entry = self.numbers(1, "the R entry", False)[0]
        self.rewards.append(((a, s, s2, o), entry, self.reward_line))

    def row(self, count: int, what: str) -> np.ndarray:
        if self.peek() == "uniform":
            self.pos += 1
            self.ensure_section_follows(what)
            return np.full(count, 1.0 / count)
        return self.numbers(count, what, True)

    def ensure_section_follows(self, what: str) -> None:
        if self.peek() is not None and not self.at_section():
            raise self.error(f"unexpected {self.peek()!r} after {what}; expected a new entry "
                             "('T:', 'O:', 'R:')")

    def reward_array(self) -> np.ndarray:
        """R with length 1 on each axis that every R entry leaves as ``*`` (see :class:`Pomdp`)."""
        full = (len(self.actions), len(self.states), len(self.states), len(self.observations))
        used = [False] * 4
        for index, values, line in self.rewards:
            for axis, i in enumerate(index):
                used[axis] |= not isinstance(i, slice)
            if np.ndim(values) == 1:
                used[3] = True
            elif np.ndim(values) == 2:
                used[2] = used[3] = True
            shape = tuple(n if u else 1 for n, u in zip(full, used, strict=True))
            if math.prod(shape) > MAX_ARRAY_ENTRIES:
                raise PomdpFormatError(
                    f"{self.source}, line {line}: this R entry makes R distinguish "
                    f"{' x '.join(map(str, shape))} cases, {math.prod(shape):,} numbers, above "
                    f"the limit of {MAX_ARRAY_ENTRIES:,} (MAX_ARRAY_ENTRIES)",
                    source=self.source, line=line,
                )
        R = np.zeros(tuple(n if u else 1 for n, u in zip(full, used, strict=True)))
        for index, values, _ in self.rewards:
            R[index] = values
        return R

    def check_rows(self, P: np.ndarray, line_of: np.ndarray, name: str, key: str) -> None:
        sums = P.sum(axis=2)
        bad = np.argwhere(np.abs(sums - 1.0) > self.tolerance)
        if bad.size == 0:
            return
        a, s = (int(i) for i in bad[0])
        state = "s'" if key == "O" else "s"
        where = f"line {line_of[a, s]}" if line_of[a, s] else "no entry sets this row"
        raise PomdpFormatError(
            f"{self.source}, {where}: the {name} row {key}[{self.actions[a]!r}, "
            f"{state}={self.states[s]!r}, :] sums to {sums[a, s]:.9g}, expected 1 "
            f"(tolerance {self.tolerance:g}); {len(bad)} row(s) of {key} are off",
            source=self.source,
            line=int(line_of[a, s]) or None,
        )
