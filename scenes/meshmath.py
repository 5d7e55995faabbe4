"""Triangle-mesh arithmetic shared by the mesh readers and the geometry: row-wise
cross products, area-weighted face normals, unit vectors, corner angles and the rows
of an index array made unique (what `np.unique(axis=0)` gives, faster).

It imports nothing of lightgap: `scenes.obj` and `scenes.geometry` both build on it.
"""

from __future__ import annotations

import numpy as np


def _unique_rows(key: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """`np.unique(key, axis=0, return_index=True, return_inverse=True)[1:]` (rows in
    lexicographic order, first occurrences), by one stable lexsort: several times faster."""
    order = np.lexsort(key.T[::-1])
    ks = key[order]
    new = np.empty(len(key), bool)
    new[:1] = True
    np.any(ks[1:] != ks[:-1], axis=1, out=new[1:])
    inverse = np.empty(len(key), np.int64)
    inverse[order] = np.cumsum(new) - 1
    return order[new], inverse


def _cross(u: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Row-wise u × v (what np.cross computes, without its overhead)."""
    out = np.empty(np.broadcast_shapes(u.shape, v.shape))
    out[:, 0] = u[:, 1] * v[:, 2] - u[:, 2] * v[:, 1]
    out[:, 1] = u[:, 2] * v[:, 0] - u[:, 0] * v[:, 2]
    out[:, 2] = u[:, 0] * v[:, 1] - u[:, 1] * v[:, 0]
    return out


def face_normals(p: np.ndarray, f: np.ndarray) -> np.ndarray:
    """Unnormalized (area-weighted) geometric normals of counter-clockwise faces."""
    p0 = p[f[:, 0]]
    return _cross(p[f[:, 1]] - p0, p[f[:, 2]] - p0)


def _unit(v: np.ndarray) -> np.ndarray:
    n = np.linalg.norm(v, axis=-1, keepdims=True)
    return np.divide(v, n, out=np.zeros_like(v), where=n > 0)


def corner_angles(p: np.ndarray, f: np.ndarray) -> np.ndarray:
    """(M, 3) interior angle of each face at each of its corners, in radians."""
    a = np.empty(f.shape)
    for k in range(3):
        u, v = p[f[:, (k + 1) % 3]] - p[f[:, k]], p[f[:, (k + 2) % 3]] - p[f[:, k]]
        a[:, k] = np.arctan2(np.linalg.norm(_cross(u, v), axis=1), np.einsum("ij,ij->i", u, v))
    return a
