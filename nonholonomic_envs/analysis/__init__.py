"""Analysis toolkit for chapter 7 (sections 7.2-7.4, 7.8.1): deciding holonomy and steering difficulty.

Everything is computed from a system's own symbolic model (`System.symbolic()`):

* `lie`: Lie brackets with the chapter's convention [f, g] = (dg/dq) f - (df/dq) g, ad^k,
  Lie derivatives (sympy), and exact numeric brackets at a point via Taylor jets.
* `filtration`: growth vector r, relative growth vector sigma, degree of nonholonomy kappa,
  accessibility rank (with drift), regularity, `classify` (Propositions 1-2), involutivity,
  Frobenius integrals h(q).
* `chained`: Murray's test, the sufficient condition, chained-form transformations.
* `brockett`: Brockett's necessary condition, Kalman rank of the linearization.
* `examples`: the chapter's analysis-only systems (omni robot, R^3 examples, ...).
* `report`: one dictionary with all of the above (the `nonholonomic-envs analyze` command).
"""

from nonholonomic_envs.analysis.brockett import brockett, kalman_rank, linearization
from nonholonomic_envs.analysis.chained import (
    ChainedTransform,
    car_transform,
    chained_form_model,
    murray_test,
    special_form,
    sufficient_test,
    transform_from_functions,
    unicycle_transform,
)
from nonholonomic_envs.analysis.filtration import (
    Analysis,
    accessibility_rank,
    analyze,
    classify,
    degree_of_nonholonomy,
    field_singularities,
    frobenius_integrals,
    generators,
    growth_vector,
    integrals,
    is_involutive,
    is_involutive_symbolic,
    is_regular,
)
from nonholonomic_envs.analysis.lie import FieldJets, ad, bracket_at, lie_bracket, lie_derivative, lyndon_words, symbolic_word, word_str

__all__ = [
    "Analysis",
    "ChainedTransform",
    "FieldJets",
    "accessibility_rank",
    "ad",
    "analyze",
    "bracket_at",
    "brockett",
    "car_transform",
    "chained_form_model",
    "classify",
    "degree_of_nonholonomy",
    "field_singularities",
    "frobenius_integrals",
    "generators",
    "growth_vector",
    "integrals",
    "is_involutive",
    "is_involutive_symbolic",
    "is_regular",
    "kalman_rank",
    "lie_bracket",
    "lie_derivative",
    "linearization",
    "lyndon_words",
    "murray_test",
    "special_form",
    "sufficient_test",
    "symbolic_word",
    "transform_from_functions",
    "unicycle_transform",
    "word_str",
]
