"""Closed forms for the filter's 2 x 2 and 3 x 3 symmetric matrices, as plain floats.

numpy spends about a microsecond on any call, however small the matrix; these take
a few dozen float operations (bench ``loc``, "extraction + matching + update").
"""

from __future__ import annotations

import math

Sym3 = tuple[float, float, float, float, float, float]
"""A symmetric 3x3 matrix as its entries ``00, 01, 02, 11, 12, 22``."""


def largest_eigenvalue_2x2(a: float, b: float, c: float) -> float:
    """Largest eigenvalue of the symmetric ``[[a, b], [b, c]]``."""
    return 0.5 * (a + c) + math.hypot(0.5 * (a - c), b)


def smallest_eigen_2x2(a: float, b: float, c: float) -> tuple[float, tuple[float, float]]:
    """Smallest eigenvalue of the symmetric ``[[a, b], [b, c]]`` and a unit
    eigenvector of it (``(1, 0)`` or ``(0, 1)`` for a diagonal matrix, the first when
    both eigenvalues are equal, as ``numpy.linalg.eigh`` gives)."""
    lam = 0.5 * (a + c) - math.hypot(0.5 * (a - c), b)
    if b == 0.0:
        return lam, ((1.0, 0.0) if a <= c else (0.0, 1.0))
    # (A - lam) v = 0: v = (b, lam - a) or (lam - c, b); the longer is the accurate one
    v0, v1 = (b, lam - a) if a >= c else (lam - c, b)
    norm = math.hypot(v0, v1)
    return lam, (v0 / norm, v1 / norm)


def inverse_sym3(p: list[list[float]]) -> Sym3:
    """Inverse of the symmetric positive definite 3x3 ``p`` (its upper triangle is
    read); ``ValueError`` when its determinant is not positive."""
    (a00, a01, a02), (_, a11, a12), (_, _, a22) = p
    c00 = a11 * a22 - a12 * a12
    c01 = a02 * a12 - a01 * a22
    c02 = a01 * a12 - a02 * a11
    det = a00 * c00 + a01 * c01 + a02 * c02
    if not det > 0.0:
        raise ValueError(f"covariance not positive definite (determinant {det:g})")
    return (c00 / det, c01 / det, c02 / det, (a00 * a22 - a02 * a02) / det,
            (a01 * a02 - a00 * a12) / det, (a00 * a11 - a01 * a01) / det)


def full(s: Sym3) -> list[list[float]]:
    """The 3x3 nested list of ``s``."""
    s00, s01, s02, s11, s12, s22 = s
    return [[s00, s01, s02], [s01, s11, s12], [s02, s12, s22]]
