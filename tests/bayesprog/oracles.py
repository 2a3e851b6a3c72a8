"""An independent oracle for the engine's answers: brute-force enumeration of small
programs in plain numpy/scipy (no bayesprog inference)."""

from __future__ import annotations

import functools
import itertools
from collections.abc import Callable, Mapping, Sequence

import numpy as np
from scipy.special import logsumexp


def enumerate_posterior(
    axes: Mapping[str, Sequence],
    log_joint: Callable[[dict], float],
    searched: Sequence[str],
) -> np.ndarray:
    """P(searched | known) ∝ Σ_{other axes} exp(log_joint(assignment)) by brute force over
    every combination of the enumerated ``axes`` (name → values); Known values are fixed
    inside ``log_joint``.  Summed in log space; returns probabilities with axes in
    ``searched`` order."""
    names = list(axes)
    full = np.empty(tuple(len(axes[n]) for n in names))
    for combo in itertools.product(*(range(len(axes[n])) for n in names)):
        full[combo] = log_joint({n: axes[n][i] for n, i in zip(names, combo, strict=True)})
    summed = tuple(i for i, n in enumerate(names) if n not in searched)
    log_p = logsumexp(full, axis=summed) if summed else full
    kept = [n for n in names if n in searched]
    log_p = np.transpose(log_p, [kept.index(n) for n in searched])
    return np.exp(log_p - logsumexp(log_p))


@functools.cache
def _reader_class():
    """pgmpy's BIFReader with its two pyparsing grammars built once per session instead of
    once per file (building them costs 0.5 s; parsing with them is pgmpy's own code)."""
    from pgmpy.readwrite import BIFReader

    grammars: dict[str, object] = {}

    class OnceBuiltGrammarBIFReader(BIFReader):
        def get_variable_grammar(self):
            if "variable" not in grammars:
                grammars["variable"] = BIFReader.get_variable_grammar(self)
            return grammars["variable"]

        def get_probability_grammar(self):
            if "probability" not in grammars:
                grammars["probability"] = BIFReader.get_probability_grammar(self)
            return grammars["probability"]

    return OnceBuiltGrammarBIFReader


@functools.cache
def pgmpy_bif_reader(path: str):
    """pgmpy's BIFReader of a BIF file (plain or .gz), parsed once per session and shared by
    the oracle tests of several modules."""
    import gzip

    opener = gzip.open if path.endswith(".gz") else open
    with opener(path, "rt") as f:
        return _reader_class()(string=f.read())
