"""A plugin that adds an element: a polynomial spring ``f(x) = Σ_k c_k x^k``, written on hbcore's
public API only (``hbcore.Element``, ``hbcore.ElementForces``, ``hbcore.hookimpl``).

It implements the element contract and nothing else: harmonic balance, the torus, the monodromy
method and the time-domain paths reach it through the one element assembly
(``hbcore/orbit/assembly.py``); no discretisation knows it exists.
"""

import numpy as np

import hbcore


class PolynomialSpring(hbcore.Element):
    """``f(x) = Σ_k c_k x^k``, ``k = 1..len(coefficients)``, on the coordinate ``wᵀq``.

    Parameters
    ----------
    coefficients : sequence of float
        ``c_1, c_2, ...``.
    direction : array_like, shape (n_dof,), optional
    """

    time_varying = False

    def __init__(self, coefficients, *, direction=None):
        self.coefficients = np.asarray(coefficients, dtype=float)
        if self.coefficients.ndim != 1 or not self.coefficients.size or not np.all(np.isfinite(self.coefficients)):
            raise hbcore.ArgumentError(f"`coefficients` must be a non-empty 1-D sequence of finite numbers, "
                                       f"got {coefficients!r}.")
        self.direction = direction

    def evaluate(self, x, v, grid, balance=None):
        c = self.coefficients
        x = np.asarray(x, dtype=float)
        # Horner for f and f' together
        f, df = np.zeros_like(x), np.zeros_like(x)
        for ck in c[::-1]:
            df = df * x + f
            f = f * x + ck
        return hbcore.ElementForces(f * x, d_x=df * x + f)

    def required_samples(self, basis):
        return basis.required_samples(self.coefficients.size)

    def time_domain(self):
        return self

    def __repr__(self):
        return f"PolynomialSpring({self.coefficients.tolist()})"


@hbcore.hookimpl
def hbcore_register_elements():
    return {"polynomial_spring": PolynomialSpring}
