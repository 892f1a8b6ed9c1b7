"""Compiled kernel of the E-step's normal equations (numba, cached on disk after the first run)."""

import numpy as np
from numba import njit


@njit(cache=True)
def gram_upper(indptr, indices, data, n):
    """Upper triangle (diagonal included) of ``XᵀX`` for CSR ``X (·, n)``, columns in any order,
    repeated columns allowed (they add up, as in the matrix they stand for)."""
    G = np.zeros((n, n))
    for i in range(len(indptr) - 1):
        for p in range(indptr[i], indptr[i + 1]):
            a, va = indices[p], data[p]
            G[a, a] += va * va
            for q in range(p + 1, indptr[i + 1]):
                b = indices[q]
                if a < b:
                    G[a, b] += va * data[q]
                elif b < a:
                    G[b, a] += va * data[q]
                else:
                    G[a, a] += 2.0 * va * data[q]
    return G
