"""Independent polynomial references shared by the tests (not project code)."""

from __future__ import annotations

import itertools

import numpy as np


def polynomial_det(mat: list[list[np.ndarray]]) -> np.ndarray:
    """Determinant of a polynomial matrix (coefficients highest first) by permutation expansion."""
    n = len(mat)
    total = np.zeros(1)
    for perm in itertools.permutations(range(n)):
        sign = round(np.linalg.det(np.eye(n)[list(perm)]))
        term = np.ones(1)
        for i in range(n):
            term = np.polymul(term, mat[i][perm[i]])
        total = np.polyadd(total, sign * term)
    return total
