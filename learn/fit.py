"""Least-squares weights of a linear-in-features map: ``theta = argmin |Phi theta - y|^2 + ...``.

Used to put a given CoM-velocity profile into the policy's features (imitation): the result
shows what the basis can represent, and serves as starting weights (``ActorCritic.warm_start``).
"""

from __future__ import annotations

import numpy as np
from hoapcom.learn.basis import GaussianBasis
from hoapcom.learn.errors import StateError


def fit_weights(
    basis: GaussianBasis, states: np.ndarray, targets: np.ndarray, ridge: float = 1e-6
) -> np.ndarray:
    """Weights ``theta`` (n_features,) minimising ``|Phi theta - y|^2 + ridge * |theta|^2``.

    ``states`` (N, 2) in the basis' units (s_x [box units], t [s]); ``targets`` (N,) the values
    to reproduce there (for the policy mean: CoM x velocities [m/s]). ``ridge`` >= 0 keeps the
    weights of features the states never excite near 0 (the least-norm solution as ridge -> 0).
    Raises StateError on mismatched shapes, non-finite values or a negative ridge.
    """
    y = np.asarray(targets, dtype=float)
    phi = basis.batch(states)
    if y.shape != (phi.shape[0],):
        raise StateError(
            f"targets must have shape ({phi.shape[0]},), one per state, got shape {y.shape}"
        )
    if not np.isfinite(y).all():
        raise StateError("targets must be finite")
    if not (np.isfinite(ridge) and ridge >= 0.0):
        raise StateError(f"ridge = {ridge!r}: give a finite number >= 0")
    # Augmented least squares: [Phi; sqrt(ridge) I] theta = [y; 0] (better conditioned than the
    # normal equations, and ridge = 0 gives numpy's least-norm solution).
    n = phi.shape[1]
    a = np.vstack([phi, np.sqrt(ridge) * np.eye(n)])
    b = np.concatenate([y, np.zeros(n)])
    theta, *_ = np.linalg.lstsq(a, b, rcond=None)
    return theta
