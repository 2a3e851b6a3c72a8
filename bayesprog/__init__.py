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

from bayesprog.config import enable_x64
from bayesprog.description import P, Program, Term
from bayesprog.distribution import Distribution
from bayesprog.errors import (
    BayesProgError,
    DataError,
    DomainError,
    FormError,
    QuestionError,
    SpecError,
    ZeroEvidenceError,
)
from bayesprog.forms import (
    AngleMixture,
    Dirac,
    Form,
    Functional,
    Gaussian,
    SetOf,
    SubProgram,
    Table,
    Uniform,
)
from bayesprog.interop import from_pgmpy, read_bif, to_pgmpy
from bayesprog.question import Question
from bayesprog.variables import Angle, Discrete, Observation, Real, Variable

__all__ = [
    "Angle",
    "AngleMixture",
    "BayesProgError",
    "DataError",
    "Dirac",
    "Discrete",
    "Distribution",
    "DomainError",
    "Form",
    "FormError",
    "Functional",
    "Gaussian",
    "Observation",
    "P",
    "Program",
    "Question",
    "QuestionError",
    "Real",
    "SetOf",
    "SpecError",
    "SubProgram",
    "Table",
    "Term",
    "Uniform",
    "Variable",
    "ZeroEvidenceError",
    "enable_x64",
    "from_pgmpy",
    "read_bif",
    "to_pgmpy",
]
