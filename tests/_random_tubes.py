"""Random admissible C-tube inputs shared by the property tests."""

from __future__ import annotations

import numpy as np

import ctubes


def smooth_directrix(rng: np.random.Generator, M: int, closed: bool = False) -> np.ndarray:
    """A smooth random space curve: a spline through a random walk with bounded turning."""
    K = int(rng.integers(4, 8))
    steps = [np.array([0.0, 0.0, 1.0])]
    for _ in range(K - 1):
        d = steps[-1] + 0.8 * rng.normal(size=3)
        steps.append(d / np.linalg.norm(d))
    Q = np.cumsum(np.array(steps), axis=0) * rng.uniform(0.8, 2.0)
    if closed:
        angles = 2 * np.pi * np.arange(K) / K
        Q = np.c_[np.cos(angles), np.sin(angles), 0.3 * rng.normal(size=K)] * 2.0 + 0.2 * rng.normal(size=(K, 3))
    return ctubes.sample_spline(Q, M, closed)


def admissible_normals(rng, X, N: int | None, max_angle_deg: float = 60.0) -> np.ndarray:
    """Plane normals within ``max_angle_deg`` of both incident edges: tilted bisectors.

    The bisector is within half the turning angle of either edge, so tilting it by
    at most ``max_angle_deg`` minus that keeps every normal admissible.
    """
    B = ctubes.bisector_normals(X)
    E = np.diff(X, axis=0)
    T = E / np.linalg.norm(E, axis=1, keepdims=True)
    turn = np.degrees(np.arccos(np.clip(np.sum(T[:-1] * T[1:], axis=1), -1, 1)))
    budget = np.maximum(max_angle_deg - np.r_[0.0, 0.5 * turn, 0.0], 0.0)
    shape = (len(X), 3) if N is None else (len(X), N, 3)
    axis = np.array(np.broadcast_to(B if N is None else B[:, None, :], shape))
    limit = budget.reshape((-1,) + (1,) * (len(shape) - 1))
    r = rng.normal(size=shape)
    r -= np.sum(r * axis, axis=-1, keepdims=True) * axis
    r /= np.linalg.norm(r, axis=-1, keepdims=True)
    angle = np.radians(rng.uniform(0, 1, size=shape[:-1] + (1,)) * limit)
    return np.cos(angle) * axis + np.sin(angle) * r


def random_apex(rng, M: int, low: float = 0.7, high: float = 1.3) -> np.ndarray:
    """Apex values in [low, high], kept away from 1 so cone apices are finite (1 is tested apart)."""
    a = rng.uniform(low, high, size=M)
    return np.where(np.abs(a - 1) < 0.02, 1.02, a)
