"""Quantiles and distribution functions of the tests' distributions (normal, chi-square, Student t, F).

The same special functions ``scipy.stats`` evaluates for these distributions (so the values are the same),
called directly from ``scipy.special``: importing ``scipy.stats`` costs most of a second (it builds the
documentation of every distribution), ``scipy.special`` a small part of that, and only when a function here
is first called.  Every argument is a float (or an array of them); probabilities in [0, 1].
"""

from __future__ import annotations


def _special():
    import scipy.special

    return scipy.special


def normal_quantile(p):
    """The standard normal quantile z with P(Z <= z) = ``p``."""
    return _special().ndtri(p)


def chi2_quantile(p, dof):
    """The chi-square quantile with ``dof`` degrees of freedom: x with P(X <= x) = ``p``."""
    return 2.0 * _special().gammaincinv(0.5 * dof, p)


def chi2_cdf(x, dof):
    """P(X <= ``x``) for a chi-square X with ``dof`` degrees of freedom."""
    return _special().chdtr(dof, x)


def t_quantile(p, dof):
    """Student's t quantile with ``dof`` degrees of freedom: t with P(T <= t) = ``p``."""
    return _special().stdtrit(dof, p)


def f_quantile(p, dof_numerator, dof_denominator):
    """The F(``dof_numerator``, ``dof_denominator``) quantile: x with P(F <= x) = ``p``."""
    return _special().fdtri(dof_numerator, dof_denominator, p)
