"""How often the network's errors make the supervisor do harm: exact probabilities on the
product of the supervisor's abstraction with a perception error model and a task model,
cross-checked by simulation and exported for PRISM and Storm.

``errormodel`` (the fitted chains, their file format), ``fit`` (from a network's streaming
output on held-out users), ``product`` (the product DTMC), ``risks`` (the spec's ``risks:``),
``solve`` (graph precomputation and sparse solves), ``analysis`` (every risk, with simulation),
``prism`` (the export). It imports ``automaton``, ``verify.logic``, ``verify.check`` and, to
fit, ``perception``.
"""

from verify.risk.analysis import Estimate, RiskAnalysis, RiskResult, risk_analysis
from verify.risk.errormodel import (
    SCHEMA_PATH,
    ErrorModel,
    ErrorModelError,
    TaskModel,
    load_error_model,
)
from verify.risk.prism import export_prism
from verify.risk.risks import Risk, parse_risks

__all__ = [
    "SCHEMA_PATH",
    "ErrorModel",
    "ErrorModelError",
    "Estimate",
    "Risk",
    "RiskAnalysis",
    "RiskResult",
    "TaskModel",
    "export_prism",
    "load_error_model",
    "parse_risks",
    "risk_analysis",
]
