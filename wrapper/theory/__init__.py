"""Kinetic theory of the fully developed window (paper section 2; wall functions of theory_notes.md).

    >>> from granseg.cases import load_case
    >>> from granseg.theory import solve_window, TheoryOptions
    >>> res = solve_window(load_case("test-II"), options=TheoryOptions(side_walls="auto"))
    >>> res.profiles[["y_over_Y", "u_over_U", "sqrtT_over_U", "phi_A"]]      # doctest: +SKIP
    >>> res.summary["slip_Y_over_U"]                                           # doctest: +SKIP
"""
from .params import TheoryOptions, TheoryParams, WallImpacts
from .solver import TheoryResult, solve_params, solve_window

__all__ = ["solve_window", "solve_params", "TheoryOptions", "TheoryParams", "TheoryResult", "WallImpacts"]
