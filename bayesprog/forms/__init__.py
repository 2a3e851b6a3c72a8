"""Parametric forms: one module per family."""

from bayesprog.forms.angle_mixture import AngleMixture
from bayesprog.forms.base import Form, Layout, TermInfo
from bayesprog.forms.dirac import Dirac
from bayesprog.forms.functional import Functional
from bayesprog.forms.gaussian import Gaussian
from bayesprog.forms.set_of import SetOf
from bayesprog.forms.slice import LikelihoodVector, PriorBelief, SensorResetting, TransitionKernel
from bayesprog.forms.subprogram import SubProgram
from bayesprog.forms.table import Table
from bayesprog.forms.uniform import Uniform

__all__ = [
    "AngleMixture",
    "Dirac",
    "Form",
    "Functional",
    "Gaussian",
    "Layout",
    "LikelihoodVector",
    "PriorBelief",
    "SensorResetting",
    "SetOf",
    "SubProgram",
    "Table",
    "TermInfo",
    "TransitionKernel",
    "Uniform",
]
