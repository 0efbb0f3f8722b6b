"""Pure pointwise physical laws (docs/model.md §2, 3 and 9).

Each function is one formula of one particle or one pair, with scalar arguments, in
plain Python: tests call it as it is, and the numba kernels call its compiled form,
``solver.kernels.jit.law(f)`` (as PySDM's backends compile its physics formulae). So the
formula a test checks is the formula the solver runs, and no kernel restates one. No
loops over particles live here (those are in ``solver.kernels``), and nothing here
imports the rest of the project.
"""
