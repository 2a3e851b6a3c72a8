"""Inference methods behind compiled questions: exact contraction, likelihood weighting."""

from bayesprog.inference.contract import contraction_path, log_contract
from bayesprog.inference.exact import exact_log_joint
from bayesprog.inference.plan import Plan, make_plan
from bayesprog.inference.sampling import likelihood_weighting

__all__ = [
    "Plan",
    "contraction_path",
    "exact_log_joint",
    "likelihood_weighting",
    "log_contract",
    "make_plan",
]
