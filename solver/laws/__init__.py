"""Pure pointwise physical laws (MODEL.md sections 2, 3 and 9).

Each function is one formula of one particle or one pair, with scalar arguments,
compiled by numba so kernels can call it and tests can check it against numbers
derived by hand. No loops over particles live here (those are ``solver.kernels``).
"""
