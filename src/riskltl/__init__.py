"""riskltl — risk-aware driving policies from LTL traffic rules.

The pipeline's stages, each a module: parse (:mod:`riskltl.formula`) → translate
(:mod:`riskltl.automaton`) → compose (:mod:`riskltl.model`) → product
(:mod:`riskltl.product`) → solve (:mod:`riskltl.synthesis`) → simulate → plot.

Examples
--------
>>> import riskltl
>>> riskltl.translate("F t").num_states
2
"""

from .errors import FragmentError, MissingExtraError, ModelError, RiskLTLError, ScenarioError, SolverError, SpecError
from .model import MDP, ComposedMDP, MarkovChain, compose
from .product import Product, Rule, build_product
from .synthesis import PolicyEvaluation, SynthesisResult, evaluate_policy, min_risk, solve
from .reachability import ReachabilityResult, solve_reachability

from .automaton import DFA, translate
from .formula import Formula, parse

__version__ = "0.1.0"

__all__ = [
    "RiskLTLError", "SpecError", "FragmentError", "ModelError", "ScenarioError", "SolverError", "MissingExtraError",
    "Formula", "parse", "DFA", "translate",
    "MDP", "MarkovChain", "ComposedMDP", "compose",
    "Rule", "Product", "build_product",
    "SynthesisResult", "PolicyEvaluation", "solve", "evaluate_policy", "min_risk",
    "ReachabilityResult", "solve_reachability",
]
