"""The summation and difference operators of Section 2.1, built once per number of links."""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import numpy as np

__all__ = ["ChainMatrices", "chain_matrices"]


@dataclass(frozen=True, eq=False)
class ChainMatrices:
    """A, D, e, ē, E, V, K and the pseudo-inverse D̄ of Section 2.1 for N links.

    ``A`` adds and ``D`` subtracts adjacent elements; with the joint convention (2.1)
    the joint angles are ``phi = -D @ theta``.
    """

    n: int
    A: np.ndarray      # (N-1, N)
    D: np.ndarray      # (N-1, N)
    e: np.ndarray      # (N,)
    e_bar: np.ndarray  # (N-1,)
    V: np.ndarray      # (N, N)  A^T (D D^T)^-1 A
    K: np.ndarray      # (N, N)  A^T (D D^T)^-1 D
    D_bar: np.ndarray  # (N, N-1)  D^T (D D^T)^-1
    DDT: np.ndarray    # (N-1, N-1)
    DDT_inv: np.ndarray
    AD_bar: np.ndarray  # (N-1, N-1)  A D̄, used in (2.33g) and (2.52)
    ADT: np.ndarray     # (N-1, N-1)  A D^T, used in (2.33e)


@lru_cache(maxsize=64)
def chain_matrices(n: int) -> ChainMatrices:
    """Operators of Section 2.1 for ``n`` links (cached; the arrays are read-only)."""
    if n < 2:
        raise ValueError(f"n_links = {n}: must be >= 2")
    eye = np.eye(n)
    A = eye[:-1] + eye[1:]
    D = eye[:-1] - eye[1:]
    DDT = D @ D.T
    DDT_inv = np.linalg.inv(DDT)
    V = A.T @ DDT_inv @ A
    K = A.T @ DDT_inv @ D
    D_bar = D.T @ DDT_inv
    arrays = dict(A=A, D=D, e=np.ones(n), e_bar=np.ones(n - 1), V=V, K=K, D_bar=D_bar,
                  DDT=DDT, DDT_inv=DDT_inv, AD_bar=A @ D_bar, ADT=A @ D.T)
    for a in arrays.values():
        a.setflags(write=False)
    return ChainMatrices(n=n, **arrays)
