"""A reader of BIF files (the bnlearn repository's format) made for speed and for clear errors.

The grammar is the interchange format of Hulten & Domingos as the bnlearn networks use it::

    network NAME { property ...; }
    variable NAME { type discrete [ N ] { s1, s2, ... }; property ...; }
    probability ( X | P1, P2 ) { (p1, p2) x1, x2, ...; ...  default x1, ...; }
    probability ( X ) { table x1, x2, ...; }

with ``//`` and ``/* */`` comments and optional double quotes around names.  It reads what
pgmpy's ``BIFReader`` reads, with the same conventions (a ``table`` lists the values of X
slowest, so that it reshapes to (|X|, Π|P_i|); a name in a probability block matches a
declaration case-insensitively when it matches no declaration exactly; states are separated
by commas, or by blanks when there is no comma), and checks what that reader does not: every
malformed input raises :class:`BifFormatError` whose message names the file and line.

Parsing is plain Python over the text with a few regular expressions: blocks are found by
position, and the numbers of a block are converted by one numpy call.

Decoding, comments, line numbers and the checking of a table's numbers are in
:mod:`bayesprog.interop.bif_text`.
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from bayesprog.interop.bif_text import (
    MAX_FILE_BYTES,
    BifFormatError,
    BifSource,
    decode_bif,
    describe_found,
    probabilities,
    skip_blanks,
    split_states,
    strip_comments,
)

__all__ = [
    "MAX_FILE_BYTES",
    "MAX_STATES",
    "MAX_TABLE_ENTRIES",
    "MAX_VARIABLES",
    "BifFormatError",
    "BifNetwork",
    "BifVariable",
    "parse_bif",
    "read_bif_network",
]

#: Upper bounds on what a file may declare (the largest bnlearn network, diabetes, has a
#: 5.5 MB file, 413 variables, at most 21 states and 190,000 entries per table).
MAX_VARIABLES = 100_000
MAX_STATES = 10_000
MAX_TABLE_ENTRIES = 2**26

# A given table is accepted when each of its distributions sums to one within this (the
# tolerance of :class:`bayesprog.forms.table.Table`).
SUM_TOLERANCE = 1e-6


@dataclass(frozen=True)
class BifVariable:
    """A declared variable: its name, its states and the position of its declaration."""

    name: str
    states: tuple[str, ...]
    position: int


@dataclass(frozen=True, eq=False)
class BifNetwork:
    """What a BIF file holds: the variables in declaration order and, per variable, its
    parents and the table P(X | parents) with axes (X, parents...) in the declared orders."""

    name: str | None
    variables: tuple[BifVariable, ...]
    parents: dict
    tables: dict
    source: str


_NAME = r"[^\s{}()\[\];,|]+"
_KEYWORD = re.compile(r"\s*(network|variable|probability)(?![^\s{(])")
_NETWORK = re.compile(r"\s*([^{]*?)\s*\{[^}]*\}", re.DOTALL)
_VARIABLE_HEAD = re.compile(r"\s*([^{]*?)\s*\{")
_TYPE = re.compile(r"\s*type\s+discrete\s*\[\s*([^\]]*?)\s*\]\s*\{([^}]*)\}\s*;")
_PROPERTY = re.compile(r"\s*property\b[^;}]*;")
_CLOSE = re.compile(r"\s*\}")
_PROB_HEAD = re.compile(r"\s*\(([^)]*)\)\s*\{")
_STATEMENT_END = re.compile(r"[;}]")


def parse_bif(data: str | bytes, source: str = "<string>") -> BifNetwork:
    """Parse the text (or bytes, possibly gzip-compressed) of a BIF file.

    Args:
        data: the file's content.
        source: the name used in error messages (a path).

    Returns:
        The :class:`BifNetwork`: variables, parents and tables P(X | parents), each table an
        array of shape (|X|, |P1|, |P2|, ...) whose distributions over X sum to one.

    Raises:
        BifFormatError: for any malformed input, naming ``source`` and the line.
    """
    if isinstance(data, bytes | bytearray | memoryview):
        text = decode_bif(bytes(data), source)
    elif isinstance(data, str):
        if len(data) > MAX_FILE_BYTES:
            raise BifFormatError(
                f"{source}:1: the text has {len(data):,} characters, more than the "
                f"{MAX_FILE_BYTES:,} a BIF file may have (MAX_FILE_BYTES)"
            )
        text = data
    else:
        raise BifFormatError(f"{source}:1: BIF content must be text or bytes, got "
                             f"{type(data).__name__}")
    src = BifSource(strip_comments(text), source)
    text = src.text
    network_name = None
    variables: dict[str, BifVariable] = {}
    blocks: list[tuple[int, str, list[str], int, int]] = []  # (pos, child, parents, body)
    pos, end = 0, len(text)
    while True:
        m = _KEYWORD.match(text, pos)
        if m is None:
            rest = text[pos:]
            if rest.strip():
                at = pos + len(rest) - len(rest.lstrip())
                raise src.error(at, f"expected 'network', 'variable' or 'probability', found "
                                    f"{describe_found(text, at)}")
            break
        kind, start = m.group(1), m.start(1)
        pos = m.end()
        if kind == "network":
            n = _NETWORK.match(text, pos)
            if n is None:
                raise src.error(start, "a network block must read 'network NAME { ... }'")
            network_name = n.group(1) or None
            pos = n.end()
        elif kind == "variable":
            pos = _parse_variable(src, start, pos, variables)
        else:
            h = _PROB_HEAD.match(text, pos)
            if h is None:
                raise src.error(start, "a probability block must start with "
                                       "'probability ( X | P1, P2 ) {'")
            child, parents = _parse_header(src, start, h.group(1))
            close = text.find("}", h.end())
            if close < 0:
                raise src.error(start, f"the probability block of {child} has no closing '}}'")
            blocks.append((start, child, parents, h.end(), close))
            pos = close + 1
    if not variables:
        raise src.error(0, "no variable is declared: this is not a BIF network (an empty file "
                           "or other text)")
    return _assemble(src, network_name, variables, blocks, end)


def _parse_variable(src: BifSource, start: int, pos: int, variables: dict) -> int:
    text = src.text
    head = _VARIABLE_HEAD.match(text, pos)
    if head is None or not head.group(1):
        raise src.error(start, "a variable block must read 'variable NAME { type discrete [ N ] "
                               "{ s1, s2, ... }; }'")
    name = head.group(1)
    if not re.fullmatch(_NAME + r"(?:\s+" + _NAME + r")*", name):
        raise src.error(start, f"{name!r} is not a valid variable name")
    if name in variables:
        raise src.error(start, f"variable {name} is declared twice (first on line "
                               f"{src.line(variables[name].position)})")
    if len(variables) >= MAX_VARIABLES:
        raise src.error(start, f"more than {MAX_VARIABLES:,} variables (MAX_VARIABLES)")
    pos = head.end()
    states = None
    while True:
        c = _CLOSE.match(text, pos)
        if c is not None:
            pos = c.end()
            break
        t = _TYPE.match(text, pos)
        if t is not None:
            if states is not None:
                raise src.error(skip_blanks(text, t.start()),
                                f"variable {name} has two type declarations")
            states = _parse_states(src, t, name)
            pos = t.end()
            continue
        p = _PROPERTY.match(text, pos)
        if p is not None:
            pos = p.end()
            continue
        at = pos + len(text[pos:]) - len(text[pos:].lstrip())
        raise src.error(at, f"in variable {name}: expected 'type discrete [ N ] {{ ... }};', "
                            f"'property ...;' or '}}', found {describe_found(text, at)}")
    if states is None:
        raise src.error(start, f"variable {name} has no 'type discrete [ N ] {{ ... }};'")
    variables[name] = BifVariable(name, states, start)
    return pos


def _parse_states(src: BifSource, t: re.Match, name: str) -> tuple[str, ...]:
    at = skip_blanks(src.text, t.start())
    count_text = t.group(1)
    if not (count_text.isascii() and count_text.isdigit()):
        raise src.error(at, f"variable {name}: the number of states [{count_text}] is "
                                   "not a non-negative integer")
    # int() refuses more than 4,300 digits; a count that long is far over the bound anyway.
    digits = len(count_text)
    shown = f"{int(count_text):,}" if digits <= 18 else f"a {digits}-digit number of"
    if digits > 18 or int(count_text) > MAX_STATES:
        raise src.error(at, f"variable {name} declares {shown} states, more than the "
                                   f"{MAX_STATES:,} a variable may have (MAX_STATES)")
    count = int(count_text)
    states = split_states(t.group(2))
    if any(not s for s in states) or not states:
        raise src.error(at, f"variable {name}: an empty state name in "
                                   f"{{{t.group(2).strip()}}}")
    if len(states) != count:
        raise src.error(at, f"variable {name} declares [{count}] states but lists "
                                   f"{len(states)}: {', '.join(states[:10])}")
    if len(set(states)) != len(states):
        dup = next(s for s in states if states.count(s) > 1)
        raise src.error(at, f"variable {name}: state {dup} is listed twice")
    return tuple(states)


def _parse_header(src: BifSource, start: int, inside: str) -> tuple[str, list[str]]:
    if "|" in inside:
        child_text, _, parent_text = inside.partition("|")
        child = child_text.strip()
        parents = [p.strip() for p in parent_text.replace(",", " ").split()]
        if "|" in parent_text:
            raise src.error(start, f"probability ( {inside.strip()} ): more than one '|'")
    else:
        words = inside.replace(",", " ").split()
        if not words:
            raise src.error(start, "probability ( ): no variable named")
        child, parents = words[0], words[1:]
    if not child or " " in child or "\t" in child:
        raise src.error(start, f"probability ( {inside.strip()} ): name one variable before '|'")
    return child, parents


def _resolve(src: BifSource, pos: int, name: str, variables: dict, folded: dict) -> str:
    if name in variables:
        return name
    match = folded.get(name.lower())
    if match is not None:
        return match
    raise src.error(pos, f"variable {name} is not declared (no 'variable {name} {{ ... }}' "
                         "block)")


def _assemble(src: BifSource, network_name, variables: dict, blocks: list, end: int) -> BifNetwork:
    folded: dict[str, str | None] = {}
    for n in variables:
        key = n.lower()
        folded[key] = None if key in folded else n
    folded = {k: v for k, v in folded.items() if v is not None}
    parents: dict[str, tuple[str, ...]] = {}
    tables: dict[str, np.ndarray] = {}
    lines: dict[str, int] = {}
    for start, child_name, parent_names, body, close in blocks:
        child = _resolve(src, start, child_name, variables, folded)
        ps = [_resolve(src, start, p, variables, folded) for p in parent_names]
        if child in parents:
            raise src.error(start, f"a second probability block for {child} (the first is on "
                                   f"line {src.line(lines[child])})")
        if child in ps:
            raise src.error(start, f"{child} is among its own parents")
        if len(set(ps)) != len(ps):
            dup = next(p for p in ps if ps.count(p) > 1)
            raise src.error(start, f"parent {dup} of {child} is listed twice")
        lines[child] = start
        parents[child] = tuple(ps)
        tables[child] = _parse_table(src, start, child, ps, variables, body, close)
    for name, v in variables.items():
        if name not in parents:
            raise src.error(v.position, f"variable {name} has no probability block")
    _check_acyclic(src, variables, parents, lines)
    return BifNetwork(network_name, tuple(variables.values()), parents, tables, src.name)


def _parse_table(src: BifSource, start: int, child: str, ps: list[str], variables: dict,
                 body: int, close: int) -> np.ndarray:
    text = src.text
    n_child = len(variables[child].states)
    cards = [len(variables[p].states) for p in ps]
    n_cols = math.prod(cards)
    label = f"P({child}{' | ' + ', '.join(ps) if ps else ''})"
    if n_child * n_cols > MAX_TABLE_ENTRIES:
        raise src.error(start, f"the table of {label} would have {n_child * n_cols:,} entries, "
                               f"more than the {MAX_TABLE_ENTRIES:,} a table may have "
                               "(MAX_TABLE_ENTRIES)")
    lookups = [{s: i for i, s in enumerate(variables[p].states)} for p in ps]
    strides = [math.prod(cards[i + 1:]) for i in range(len(cards))]
    table = None
    default = None
    columns: list[int] = []
    rows: list[str] = []
    row_pos: list[int] = []
    pos = body
    while pos < close:
        semi = text.find(";", pos, close)
        stmt_end = close if semi < 0 else semi
        raw = text[pos:stmt_end]
        stripped = raw.strip()
        at = pos + len(raw) - len(raw.lstrip())
        if not stripped:
            pos = stmt_end + 1
            continue
        if semi < 0:
            raise src.error(at, f"in {label}: missing ';' after {describe_found(text, at)}")
        if stripped.startswith("table") and (len(stripped) == 5 or not stripped[5].isalnum()):
            if table is not None or rows or default is not None:
                raise src.error(at, f"in {label}: 'table' must be the only entry of the block")
            tokens = stripped[5:].replace(",", " ").split()
            values = probabilities(src, tokens, [(at, f"the table of {label}")],
                                   max(1, len(tokens)))
            if values.size != n_child * n_cols:
                raise src.error(at, f"the table of {label} has {values.size} numbers, expected "
                                    f"{n_child * n_cols} ({n_child} states of {child}"
                                    + "".join(f" × {c} of {p}" for c, p in zip(cards, ps,
                                                                                 strict=True))
                                    + ")")
            table = values.reshape(n_child, n_cols)
            table_at = at
        elif stripped.startswith("default") and (len(stripped) == 7
                                                 or not stripped[7].isalnum()):
            if default is not None or table is not None:
                raise src.error(at, f"in {label}: a second 'default' or a 'table' with it")
            tokens = stripped[7:].replace(",", " ").split()
            values = probabilities(src, tokens, [(at, f"the default row of {label}")],
                              max(1, len(tokens)))
            if values.size != n_child:
                raise src.error(at, f"the default row of {label} has {values.size} numbers, "
                                    f"expected {n_child} (the states of {child})")
            default = (values, at)
        elif stripped.startswith("("):
            if table is not None:
                raise src.error(at, f"in {label}: 'table' must be the only entry of the block")
            shut = stripped.find(")")
            if shut < 0:
                raise src.error(at, f"in {label}: a row's parent states lack their ')'")
            given = split_states(stripped[1:shut])
            if len(given) != len(ps):
                raise src.error(at, f"in {label}: the row ({stripped[1:shut].strip()}) gives "
                                    f"{len(given)} parent states, expected {len(ps)}")
            col = 0
            for s, lookup, stride, p in zip(given, lookups, strides, ps, strict=True):
                i = lookup.get(s)
                if i is None:
                    raise src.error(at, f"in {label}: {s!r} is not a state of {p} (states: "
                                        f"{', '.join(variables[p].states[:12])})")
                col += i * stride
            tokens = stripped[shut + 1:].replace(",", " ").split()
            if len(tokens) != n_child:
                raise src.error(at, f"the row ({stripped[1:shut].strip()}) of {label} has "
                                    f"{len(tokens)} numbers, expected {n_child} (the states "
                                    f"of {child})")
            columns.append(col)
            rows.extend(tokens)
            row_pos.append(at)
        else:
            raise src.error(at, f"in {label}: expected 'table', 'default' or '(parent states)', "
                                f"found {describe_found(text, at)}")
        pos = stmt_end + 1
    if table is None:
        table = np.empty((n_child, n_cols))
        given_cols = np.zeros(n_cols, dtype=bool)
        if rows:
            cols = np.asarray(columns)
            counts = np.bincount(cols, minlength=n_cols)
            if counts.max() > 1:
                dup = int(np.flatnonzero(counts > 1)[0])
                second = [p for c, p in zip(columns, row_pos, strict=True) if c == dup][1]
                raise src.error(second, f"in {label}: a second row for "
                                        f"({_config(variables, ps, cards, dup)})")
            where = [(p, f"in {label}") for p in row_pos]
            table[:, cols] = probabilities(src, rows, where, n_child).reshape(len(cols), n_child).T
            given_cols[cols] = True
        if not given_cols.all():
            if default is None:
                missing = int(np.flatnonzero(~given_cols)[0])
                where = f"({_config(variables, ps, cards, missing)})" if ps else "the table"
                raise src.error(start, f"{label} gives no probabilities for {where} and no "
                                       "'default' row")
            table[:, ~given_cols] = default[0][:, None]
        positions = {c: p for c, p in zip(columns, row_pos, strict=True)}
    else:
        positions = dict.fromkeys(range(n_cols), table_at)
    sums = table.sum(axis=0)
    bad = np.flatnonzero(np.abs(sums - 1.0) > SUM_TOLERANCE)
    if bad.size:
        c = int(bad[0])
        where = f" for ({_config(variables, ps, cards, c)})" if ps else ""
        at = positions.get(c, default[1] if default is not None else start)
        raise src.error(at, f"the probabilities of {label}{where} sum to {sums[c]:.9g}, not 1")
    return table.reshape(n_child, *cards)


def _config(variables: dict, ps: list[str], cards: list[int], col: int) -> str:
    idx = np.unravel_index(col, cards) if cards else ()
    return ", ".join(variables[p].states[i] for p, i in zip(ps, idx, strict=True))


def _check_acyclic(src: BifSource, variables: dict, parents: dict, lines: dict) -> None:
    children: dict[str, list[str]] = {n: [] for n in variables}
    waiting = {n: len(parents[n]) for n in variables}
    for n, ps in parents.items():
        for p in ps:
            children[p].append(n)
    ready = [n for n, k in waiting.items() if k == 0]
    done = 0
    while ready:
        n = ready.pop()
        done += 1
        for c in children[n]:
            waiting[c] -= 1
            if waiting[c] == 0:
                ready.append(c)
    if done < len(variables):
        # Walk parents from a variable left over until one repeats: that is a cycle.
        node = next(n for n, k in waiting.items() if k > 0)
        path: list[str] = []
        seen: dict[str, int] = {}
        while node not in seen:
            seen[node] = len(path)
            path.append(node)
            node = next(p for p in parents[node] if waiting[p] > 0)
        cycle = [*path[seen[node]:], node]
        cycle.reverse()
        raise src.error(lines[cycle[-1]], f"the parents form a cycle: {' → '.join(cycle)}")


def read_bif_network(path: str | Path) -> BifNetwork:
    """Parse the BIF file at ``path`` (plain or gzip-compressed); see :func:`parse_bif`."""
    path = Path(path)
    with open(path, "rb") as f:
        data = f.read(MAX_FILE_BYTES + 1)
    return parse_bif(data, str(path))


def to_program(network: BifNetwork, name: str | None = None):
    """The program P(X1 … Xn) = Π_i P(X_i | parents(X_i)) of a parsed BIF network: one
    Discrete variable per declaration (states in the declared order), one Table term per
    probability block, terms parents first."""
    from bayesprog.description import P, Program
    from bayesprog.forms.table import Table
    from bayesprog.variables import Discrete

    variables = {v.name: Discrete(v.name, v.states) for v in network.variables}
    terms = [
        P(variables[n], given=[variables[p] for p in network.parents[n]],
          form=Table(probs=network.tables[n]))
        for n in _topological(network)
    ]
    return Program(list(variables.values()), terms, name=name or network.name)


def _topological(network: BifNetwork) -> list[str]:
    """The variables, parents before children, otherwise in declaration order."""
    placed: set[str] = set()
    order: list[str] = []
    pending = [v.name for v in network.variables]
    while pending:
        rest = []
        for n in pending:
            if all(p in placed for p in network.parents[n]):
                placed.add(n)
                order.append(n)
            else:
                rest.append(n)
        pending = rest
    return order


def read_bif(path: str | Path, name: str | None = None):
    """The program of a BIF file (plain or gzip-compressed), read by :func:`parse_bif`; the
    program is named ``name`` or after the file (its stem, without ``.bif``)."""
    path = Path(path)
    stem = path.name
    for suffix in (".gz", ".bif"):
        if stem.endswith(suffix):
            stem = stem[: -len(suffix)]
    return to_program(read_bif_network(path), name=name or stem)
