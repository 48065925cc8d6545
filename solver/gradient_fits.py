"""The names of the surface-gradient fits (a module of its own so that command lines can list
them without importing the compiled kernels).

"linear" is the first-order fit of Eq. 3.23; "quadratic" and "cubic" are the second-order
fits of :mod:`solver.polynomial_fit` (a polynomial in each panel's tangent frame, through
positions measured on the surface). Cubic is the default: docs/theory.md section 5.
"""

GRADIENT_FITS = ("linear", "quadratic", "cubic")
DEFAULT_GRADIENT = "cubic"
