"""Turning variable names into variable indices once, when a family first meets its problem."""

from __future__ import annotations

import numpy as np

from theograph.errors import InputError


def resolve(problem, names, kind: str, n: int, what: str) -> np.ndarray:
    """Indices (n,) of the variables ``names`` (one name, or n names) that must be of ``kind``."""
    one = isinstance(names, str)
    names = [names] if one else list(names)
    if not one and len(names) != n:
        raise InputError(f"{what}: expected {n} {kind} names, got {len(names)}")
    cache: dict[str, int] = {}
    for nm in dict.fromkeys(names):  # each distinct name once, in order of first use
        var = problem.by_name.get(nm)
        if var is None:
            raise InputError(f"{what}: observation {names.index(nm)} refers to unknown {kind} {nm!r}")
        if var.kind != kind:
            raise InputError(f"{what}: {nm!r} is a {var.kind}, not a {kind}")
        cache[nm] = var.index
    if one:
        return np.full(n, cache[names[0]])
    return np.fromiter(map(cache.__getitem__, names), int, n)
