"""Quantiles and distribution functions of the tests' distributions (normal, chi-square, Student t, F).

The normal, chi-square and t functions are evaluated in plain Python (``math``): importing ``scipy.special``
costs a fresh process about as much as a small network's whole adjustment, and every adjustment's global
test and outlier tests need them.  The normal quantile is the standard library's (``statistics.NormalDist``,
Wichura's algorithm AS 241).  The chi-square distribution is the regularized incomplete gamma function
(series below its mean, continued fraction above: Press et al., *Numerical Recipes*, 3rd ed., 2007, 6.2),
Student's t the regularized incomplete beta function (ibid., 6.4); their kernels ``x^a e^-x / Gamma(a)`` and
``x^a (1-x)^b / B(a, b)`` are written through ``log1p`` and Stirling's series (Loader, "Fast and accurate
computation of binomial probabilities", 2000), so that they keep their digits at many degrees of freedom.
The quantiles invert these by Halley's (chi-square) and Newton's (t) method.  Relative error of the
quantiles (``tests/test_distributions.py``, against ``scipy.stats`` and an arbitrary-precision check): below
1e-14 up to 1000 degrees of freedom; for t 6e-14 at 1e4, 4e-13 at 1e5 and 4e-12 at 1e6, where the argument
``dof / (dof + t^2)`` of the incomplete beta function lies within 1e-4 of one and its last bit counts.
The F quantile, used only for confidence regions with an estimated variance factor, calls
``scipy.special`` when first asked.

Every argument is a float (or an array of them: the result is then an array of the same shape);
probabilities in [0, 1].
"""

from __future__ import annotations

import math
import numbers

_EPS = 2.220446049250313e-16  # double precision's machine epsilon
_TINY = 1e-300  # the continued fractions' guard against a zero denominator
_LOG_SQRT_2PI = 0.5 * math.log(2.0 * math.pi)


def _elementwise(f):
    """``f`` of floats, applied to every element where an argument is an array."""

    def g(*args):
        if all(isinstance(a, numbers.Real) for a in args):
            return f(*map(float, args))
        import numpy as np

        return np.vectorize(f, otypes=[float])(*args)

    g.__name__, g.__doc__, g.__wrapped__ = f.__name__, f.__doc__, f
    return g


def _stirling_error(a: float) -> float:
    """``lgamma(a) - ((a - 1/2) log a - a + log sqrt(2 pi))`` for ``a > 0``."""
    if a < 15.0:
        return math.lgamma(a) - ((a - 0.5) * math.log(a) - a + _LOG_SQRT_2PI)
    a2 = a * a  # Stirling's series; the next term is below 2e-16 from a = 15
    return (1 / 12 - (1 / 360 - (1 / 1260 - (1 / 1680 - 1 / (1188 * a2)) / a2) / a2) / a2) / a


def _log_gamma_kernel(a: float, x: float) -> float:
    """``log(x^a e^-x / Gamma(a))`` for ``a, x > 0``, without the cancellation of its three large terms."""
    if a < 15.0:
        return a * math.log(x) - x - math.lgamma(a)
    t = (x - a) / a
    return -a * (t - math.log1p(t)) + 0.5 * math.log(a) - _LOG_SQRT_2PI - _stirling_error(a)


def _gamma_pq(a: float, x: float) -> tuple[float, float]:
    """The regularized incomplete gamma functions ``(P(a, x), Q(a, x))``; the smaller one is accurate to its
    last digits, the other is one minus it."""
    if x <= 0.0:
        return 0.0, 1.0
    kernel = math.exp(_log_gamma_kernel(a, x))
    if x < a + 1.0:  # the series of P converges fast below the mean
        term = total = 1.0 / a
        n = a
        while abs(term) > _EPS * abs(total):
            n += 1.0
            term *= x / n
            total += term
        p = kernel * total
        return p, 1.0 - p
    b = x + 1.0 - a  # Q's continued fraction, modified Lentz
    c, d = 1.0 / _TINY, 1.0 / b
    h = d
    i = 0
    while True:
        i += 1
        an = -i * (i - a)
        b += 2.0
        d = an * d + b
        d = 1.0 / (d if abs(d) > _TINY else _TINY)
        c = b + an / c
        c = c if abs(c) > _TINY else _TINY
        delta = d * c
        h *= delta
        if abs(delta - 1.0) <= _EPS:
            break
    q = kernel * h
    return 1.0 - q, q


def _gamma_quantile(a: float, p: float) -> float:
    """x with ``P(a, x) = p``: the quantile of the standard gamma distribution of shape ``a``."""
    if p <= 0.0:
        return 0.0
    if p >= 1.0:
        return math.inf
    upper = p > 0.5
    target = 1.0 - p if upper else p  # exact for p > 0.5; the smaller tail keeps its digits
    if a > 1.0:  # Wilson and Hilferty's cube-root normal approximation
        z = -normal_quantile(target) if upper else normal_quantile(target)
        x = max(1e-3, a * (1.0 - 1.0 / (9.0 * a) + z / (3.0 * math.sqrt(a))) ** 3)
    else:
        t = 1.0 - a * (0.253 + a * 0.12)
        x = (p / t) ** (1.0 / a) if p < t else 1.0 - math.log1p(-(p - t) / (1.0 - t))
    for _ in range(100):
        P, Q = _gamma_pq(a, x)
        err = (target - Q) if upper else (P - target)  # = P(a, x) - p
        density = math.exp(_log_gamma_kernel(a, x)) / x
        if density == 0.0:
            break
        u = err / density
        step = u / (1.0 - 0.5 * min(1.0, u * ((a - 1.0) / x - 1.0)))  # Halley
        x_new = x - step
        if x_new <= 0.0:
            x_new = 0.5 * x
        if abs(x_new - x) <= 4.0 * _EPS * x:
            return x_new
        x = x_new
    return x


def _log_beta(a: float, b: float) -> float:
    """``log B(a, b)``, through Stirling's series where ``a`` or ``b`` is large."""
    if a < b:
        a, b = b, a
    if a < 15.0:
        return math.lgamma(a) + math.lgamma(b) - math.lgamma(a + b)
    # lgamma(a) - lgamma(a + b), written without the cancellation of its large terms
    diff = (-(a - 0.5) * math.log1p(b / a) - b * math.log(a + b) + b
            + _stirling_error(a) - _stirling_error(a + b))
    return math.lgamma(b) + diff


def _beta_fraction(a: float, b: float, x: float) -> float:
    """The continued fraction of ``I_x(a, b) a B(a, b) / (x^a (1 - x)^b)`` (modified Lentz)."""
    qab, qap, qam = a + b, a + 1.0, a - 1.0
    c, d = 1.0, 1.0 - qab * x / qap
    d = 1.0 / (d if abs(d) > _TINY else _TINY)
    h = d
    for m in range(1, 10_000):
        m2 = 2 * m
        for an in (m * (b - m) * x / ((qam + m2) * (a + m2)),
                   -(a + m) * (qab + m) * x / ((a + m2) * (qap + m2))):
            d = 1.0 + an * d
            d = 1.0 / (d if abs(d) > _TINY else _TINY)
            c = 1.0 + an / c
            c = c if abs(c) > _TINY else _TINY
            delta = d * c
            h *= delta
        if abs(delta - 1.0) <= _EPS:
            break
    return h


def _beta_regularized(a: float, b: float, x: float, y: float, log_x: float, log_y: float) -> float:
    """``I_x(a, b)`` given ``x``, ``y = 1 - x`` and their logarithms, each computed without cancellation."""
    if x <= 0.0:
        return 0.0
    if y <= 0.0:
        return 1.0
    front = math.exp(a * log_x + b * log_y - _log_beta(a, b))
    if x < (a + 1.0) / (a + b + 2.0):
        return front * _beta_fraction(a, b, x) / a
    return 1.0 - front * _beta_fraction(b, a, y) / b


def _t_part(t: float, dof: float, tail: bool) -> tuple[float, float]:
    """For ``t >= 0``: ``(P(T > t) if tail else P(0 <= T <= t), density at t)`` of Student's t with ``dof``
    degrees of freedom; each of the two probabilities from its own incomplete beta function, since the other
    one's complement would lose its digits."""
    r = t * t / dof
    log_x = -math.log1p(r)  # x = 1 / (1 + r), y = 1 - x = r / (1 + r)
    log_y = math.log(r) + log_x if r > 0.0 else -math.inf
    x, y = 1.0 / (1.0 + r), r / (1.0 + r)
    a = 0.5 * dof
    if tail:
        part = 0.5 * _beta_regularized(a, 0.5, x, y, log_x, log_y)
    else:
        part = 0.5 * _beta_regularized(0.5, a, y, x, log_y, log_x)
    density = math.exp(-(a + 0.5) * math.log1p(r) - 0.5 * math.log(dof) - _log_beta(0.5, a))
    return part, density


@_elementwise
def normal_quantile(p):
    """The standard normal quantile z with P(Z <= z) = ``p``."""
    if p <= 0.0 or p >= 1.0:
        return -math.inf if p == 0.0 else math.inf if p == 1.0 else math.nan
    from statistics import NormalDist

    return NormalDist().inv_cdf(p)


@_elementwise
def chi2_quantile(p, dof):
    """The chi-square quantile with ``dof`` degrees of freedom: x with P(X <= x) = ``p``."""
    return 2.0 * _gamma_quantile(0.5 * dof, p)


@_elementwise
def chi2_cdf(x, dof):
    """P(X <= ``x``) for a chi-square X with ``dof`` degrees of freedom."""
    return _gamma_pq(0.5 * dof, 0.5 * x)[0]


@_elementwise
def t_quantile(p, dof):
    """Student's t quantile with ``dof`` degrees of freedom: t with P(T <= t) = ``p``."""
    if p <= 0.0 or p >= 1.0:
        return -math.inf if p == 0.0 else math.inf if p == 1.0 else math.nan
    if p == 0.5:
        return 0.0
    sign = 1.0 if p > 0.5 else -1.0
    tail = 1.0 - p if p > 0.5 else p  # exact; so is |p - 1/2| from 1/4 to 3/4
    return sign * (_t_upper_quantile(tail, dof) if tail < 0.25 else _t_centre_quantile(abs(p - 0.5), dof))


def _t_centre_quantile(c: float, dof: float) -> float:
    """t > 0 with P(0 <= T <= t) = ``c`` (``c <= 1/4``), by Newton's method from the normal quantile."""
    t = normal_quantile(0.5 + c) * (1.0 + 1.0 / dof)
    for _ in range(100):
        centre, density = _t_part(t, dof, tail=False)
        t_new = max(t - (centre - c) / density, 0.5 * t)
        if abs(t_new - t) <= 4.0 * _EPS * t:
            return t_new
        t = t_new
    return t


def _t_upper_quantile(q: float, dof: float) -> float:
    """t > 0 with P(T > t) = ``q`` (``q <= 1/4``), by Newton's method on log P(T > t) against log t: the
    tail falls like a power of t for few degrees of freedom, a straight line there."""
    z = -normal_quantile(q)
    s = math.log(z + (z ** 3 + z) / (4.0 * dof))  # Cornish and Fisher's first term
    log_q = math.log(q)
    for _ in range(100):
        t = math.exp(s)
        tail, density = _t_part(t, dof, tail=True)
        s_new = s + (math.log(tail) - log_q) * tail / (density * t)  # d log(tail) / d log(t) = -density t / tail
        if abs(s_new - s) <= 2.0 * _EPS:
            return math.exp(s_new)
        s = s_new
    return math.exp(s)


def f_quantile(p, dof_numerator, dof_denominator):
    """The F(``dof_numerator``, ``dof_denominator``) quantile: x with P(F <= x) = ``p``."""
    import scipy.special

    return scipy.special.fdtri(dof_numerator, dof_denominator, p)
