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
from bayesprog.observations import LogLikelihoodObservation, TableObservation, VectorObservation
from bayesprog.plotting import plot_angle_mixture
from bayesprog.pomdp_format import Pomdp, PomdpFormatError, parse_pomdp, read_pomdp
from bayesprog.question import Question
from bayesprog.transitions import DenseTransition, SparseTransition, as_transition
from bayesprog.variables import Angle, Discrete, Observation, Real, Variable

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
