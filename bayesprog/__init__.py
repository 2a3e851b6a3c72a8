"""bayesprog — Bayesian Programming (Lebeltel, Bessière, Diard, Mazer) in JAX.

A program is a description — variables, a decomposition of their joint distribution into
terms P(L | R), a parametric form per term, parameters identified from data — and
questions P(Searched | Known) compiled into jitted functions::

    import bayesprog as bp
    X = bp.Discrete("X", ["a", "b"]); Y = bp.Real("Y")
    prog = bp.Program([X, Y], [bp.P(X, form=bp.Uniform()),
                               bp.P(Y, given=X, form=bp.Gaussian())])
    prog = prog.identify({"X": ["a", "b", "a"], "Y": [0.1, 2.0, -0.2]})
    d = prog.ask(searched=X, known=Y)({"Y": 0.3})   # P(X | Y = 0.3)
"""

# Each public name is imported from its module on first use (module __getattr__), so that
# ``import bayesprog`` loads neither JAX nor pgmpy; ``from bayesprog import X`` and
# ``bayesprog.X`` work as if the names were imported here.

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING, Any

from bayesprog import _cache  # noqa: F401 - compiled kernels cached outside the package

_WHERE = {
    "enable_x64": "bayesprog.config",
    "expected_entropy": "bayesprog.decision",
    "min_entropy_action": "bayesprog.decision",
    "most_likely_state_action": "bayesprog.decision",
    "qmdp_action": "bayesprog.decision",
    "qmdp_values": "bayesprog.decision",
    "value_iteration": "bayesprog.decision",
    "P": "bayesprog.description",
    "Program": "bayesprog.description",
    "Term": "bayesprog.description",
    "Distribution": "bayesprog.distribution",
    "BayesFilter": "bayesprog.dynamic",
    "FilterResult": "bayesprog.dynamic",
    "SmootherResult": "bayesprog.dynamic",
    "BayesProgError": "bayesprog.errors",
    "DataError": "bayesprog.errors",
    "DomainError": "bayesprog.errors",
    "FormError": "bayesprog.errors",
    "QuestionError": "bayesprog.errors",
    "SpecError": "bayesprog.errors",
    "ZeroEvidenceError": "bayesprog.errors",
    "AngleMixture": "bayesprog.forms",
    "Dirac": "bayesprog.forms",
    "Form": "bayesprog.forms",
    "Functional": "bayesprog.forms",
    "Gaussian": "bayesprog.forms",
    "SetOf": "bayesprog.forms",
    "SubProgram": "bayesprog.forms",
    "Table": "bayesprog.forms",
    "Uniform": "bayesprog.forms",
    "LikelihoodVector": "bayesprog.forms",
    "PriorBelief": "bayesprog.forms",
    "SensorResetting": "bayesprog.forms",
    "TransitionKernel": "bayesprog.forms",
    "Resetting": "bayesprog.filtering",
    "VectorObservation": "bayesprog.observations",
    "from_pgmpy": "bayesprog.interop",
    "read_bif": "bayesprog.interop",
    "to_pgmpy": "bayesprog.interop",
    "LogLikelihoodObservation": "bayesprog.observations",
    "TableObservation": "bayesprog.observations",
    "plot_angle_mixture": "bayesprog.plotting",
    "Pomdp": "bayesprog.pomdp_format",
    "PomdpFormatError": "bayesprog.pomdp_format",
    "parse_pomdp": "bayesprog.pomdp_format",
    "read_pomdp": "bayesprog.pomdp_format",
    "Question": "bayesprog.question",
    "DenseTransition": "bayesprog.transitions",
    "SparseTransition": "bayesprog.transitions",
    "as_transition": "bayesprog.transitions",
    "Angle": "bayesprog.variables",
    "Discrete": "bayesprog.variables",
    "Observation": "bayesprog.variables",
    "Real": "bayesprog.variables",
    "Variable": "bayesprog.variables",
}

if TYPE_CHECKING:  # for static analysis and editors: the names, eagerly
    from bayesprog.config import enable_x64
    from bayesprog.decision import (
        expected_entropy,
        min_entropy_action,
        most_likely_state_action,
        qmdp_action,
        qmdp_values,
        value_iteration,
    )
    from bayesprog.description import P, Program, Term
    from bayesprog.distribution import Distribution
    from bayesprog.dynamic import BayesFilter, FilterResult, SmootherResult
    from bayesprog.errors import (
        BayesProgError,
        DataError,
        DomainError,
        FormError,
        QuestionError,
        SpecError,
        ZeroEvidenceError,
    )
    from bayesprog.filtering import Resetting
    from bayesprog.forms import (
        AngleMixture,
        Dirac,
        Form,
        Functional,
        Gaussian,
        LikelihoodVector,
        PriorBelief,
        SensorResetting,
        SetOf,
        SubProgram,
        Table,
        TransitionKernel,
        Uniform,
    )
    from bayesprog.interop import from_pgmpy, read_bif, to_pgmpy
    from bayesprog.observations import (
        LogLikelihoodObservation,
        TableObservation,
        VectorObservation,
    )
    from bayesprog.plotting import plot_angle_mixture
    from bayesprog.pomdp_format import Pomdp, PomdpFormatError, parse_pomdp, read_pomdp
    from bayesprog.question import Question
    from bayesprog.transitions import DenseTransition, SparseTransition, as_transition
    from bayesprog.variables import Angle, Discrete, Observation, Real, Variable


def __getattr__(name: str) -> Any:
    module = _WHERE.get(name)
    if module is None:
        raise AttributeError(f"module 'bayesprog' has no attribute {name!r}")
    value = getattr(importlib.import_module(module), name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(__all__))


__all__ = [
    "Angle",
    "AngleMixture",
    "BayesFilter",
    "BayesProgError",
    "DataError",
    "DenseTransition",
    "Dirac",
    "Discrete",
    "Distribution",
    "DomainError",
    "FilterResult",
    "Form",
    "FormError",
    "Functional",
    "Gaussian",
    "LikelihoodVector",
    "LogLikelihoodObservation",
    "Observation",
    "P",
    "Pomdp",
    "PomdpFormatError",
    "PriorBelief",
    "Program",
    "Question",
    "QuestionError",
    "Real",
    "Resetting",
    "SensorResetting",
    "SetOf",
    "SmootherResult",
    "SparseTransition",
    "SpecError",
    "SubProgram",
    "Table",
    "TableObservation",
    "Term",
    "TransitionKernel",
    "Uniform",
    "Variable",
    "VectorObservation",
    "ZeroEvidenceError",
    "as_transition",
    "enable_x64",
    "expected_entropy",
    "from_pgmpy",
    "min_entropy_action",
    "most_likely_state_action",
    "parse_pomdp",
    "plot_angle_mixture",
    "qmdp_action",
    "qmdp_values",
    "read_bif",
    "read_pomdp",
    "to_pgmpy",
    "value_iteration",
]
