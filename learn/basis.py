"""Gaussian radial basis features on an even grid over the 2-D state box, and a metre scaler.

The state is ``x = (s_x, t)`` already in the basis' units: ``s_x`` in the box units of the paper
(-1..0) and ``t`` in seconds. Mapping the CoM x position [m] onto the box is *not* the learner's
business; :class:`AffineStateScaler` is the small helper the composition root uses for it.

Feature layout: ``phi`` has shape ``(n_x * n_t,)``, index ``i = i_x * n_t + i_t`` (C order over the
grid ``(n_x, n_t)``), so ``theta.reshape(basis.shape)`` is the policy map with s_x along rows.

Compact support in time (``t_support = c > 0``, unnormalised features only): each time Gaussian
is cut at ``c`` widths from its centre and shifted down by its value there,
``h(z) = max(exp(-z^2 / 2) - exp(-c^2 / 2), 0)`` with ``z = (t - t_j) / w_t``, so it is
continuous and exactly 0 beyond ``c`` widths. Every feature is then exactly 0 before
:attr:`GaussianBasis.support_start` (and after :attr:`GaussianBasis.support_end`): a policy
on such a basis acts with exactly 0 m/s there, which lets the simulator play the part of the
episode before it once for every policy (``hoapcom.sim.episode.PunchEnv.reset_shared``).
"""

from __future__ import annotations

import numpy as np
from hoapcom.learn.config import LearnerConfig
from hoapcom.learn.errors import LearnConfigError, StateError


class GaussianBasis:
    """Separable Gaussian basis ``phi_ij(x) = g_i(s_x) h_j(t)`` on a ``(n_x, n_t)`` grid.

    Centres: ``linspace(low, high, n)`` per axis; width per axis: ``width_scale * spacing``.
    With ``normalized=True`` the features sum to 1 at every state (a partition of unity), computed
    per axis with a max-shift so states far outside the box still give a well-defined ``phi``
    (it tends to the nearest edge's features instead of 0/0).
    """

    def __init__(
        self,
        n_x: int = 10,
        n_t: int = 10,
        x_range: tuple[float, float] = (-1.0, 0.0),
        t_range: tuple[float, float] = (0.5, 4.0),
        width_scale: float = 1.0,
        normalized: bool = True,
        t_support: float = 0.0,
    ) -> None:
        """Build the grid. ``x_range`` in box units, ``t_range`` in s, ``width_scale`` > 0,
        ``t_support`` [widths] 0 (Gaussians everywhere) or >= 1 (unnormalised only)."""
        # Reuse the config's validation so the messages are identical.
        cfg = LearnerConfig(
            n_basis_x=n_x,
            n_basis_t=n_t,
            x_low=x_range[0],
            x_high=x_range[1],
            t_low=t_range[0],
            t_high=t_range[1],
            width_scale=width_scale,
            normalized=normalized,
            t_support=t_support,
        )
        self.shape: tuple[int, int] = (cfg.n_basis_x, cfg.n_basis_t)
        self.normalized: bool = cfg.normalized
        self.width_scale: float = cfg.width_scale
        self._cx = np.linspace(cfg.x_low, cfg.x_high, cfg.n_basis_x)
        self._ct = np.linspace(cfg.t_low, cfg.t_high, cfg.n_basis_t)
        self._wx = cfg.width_scale * (cfg.x_high - cfg.x_low) / (cfg.n_basis_x - 1)
        self._wt = cfg.width_scale * (cfg.t_high - cfg.t_low) / (cfg.n_basis_t - 1)
        self._cx.flags.writeable = False
        self._ct.flags.writeable = False
        self.t_support: float = cfg.t_support
        # h(z) = exp(-z^2/2) - cut where z^2 < support^2, else exactly 0
        self._z2_max = cfg.t_support**2 if cfg.t_support else np.inf
        self._cut = float(np.exp(-0.5 * self._z2_max)) if cfg.t_support else 0.0
        # Per-axis scratch buffers: the only state reused between calls (phi itself is not).
        self._gx = np.empty(cfg.n_basis_x)
        self._gt = np.empty(cfg.n_basis_t)

    @classmethod
    def from_config(cls, config: LearnerConfig) -> GaussianBasis:
        """Build the basis described by a :class:`LearnerConfig`."""
        return cls(
            n_x=config.n_basis_x,
            n_t=config.n_basis_t,
            x_range=(config.x_low, config.x_high),
            t_range=(config.t_low, config.t_high),
            width_scale=config.width_scale,
            normalized=config.normalized,
            t_support=config.t_support,
        )

    @property
    def support_start(self) -> float:
        """Time [s] before which every feature is exactly 0 (-inf without ``t_support``)."""
        if not self.t_support:
            return -np.inf
        return float(self._ct[0] - self.t_support * self._wt)

    @property
    def support_end(self) -> float:
        """Time [s] after which every feature is exactly 0 (+inf without ``t_support``)."""
        if not self.t_support:
            return np.inf
        return float(self._ct[-1] + self.t_support * self._wt)

    @property
    def n_features(self) -> int:
        """Number of features ``n_x * n_t``."""
        return self.shape[0] * self.shape[1]

    @property
    def widths(self) -> np.ndarray:
        """Gaussian widths (standard deviations) per axis: (2,) [box units, s]."""
        return np.array([self._wx, self._wt])

    @property
    def centres(self) -> np.ndarray:
        """Centres of all features in feature order: (n_features, 2) [box units, s]."""
        gx, gt = np.meshgrid(self._cx, self._ct, indexing="ij")
        return np.stack([gx.ravel(), gt.ravel()], axis=1)

    def __call__(self, x: np.ndarray, out: np.ndarray | None = None) -> np.ndarray:
        """Features at one state: x (2,) = (s_x [box units], t [s]) -> phi (n_features,).

        Without ``out`` a fresh array is returned (safe to keep). With ``out`` (a C-contiguous
        float64 array of shape (n_features,)) the result is written there and ``out`` is returned;
        it is then the caller's buffer and is overwritten by the next call that uses it.
        """
        x = np.asarray(x, dtype=float)
        if x.shape != (2,):
            raise StateError(f"state must have shape (2,) = (s_x, t), got shape {x.shape}")
        if not np.isfinite(x).all():
            raise StateError(f"state must be finite, got {x}")
        if out is None:
            out = np.empty(self.n_features)
        elif out.shape != (self.n_features,) or out.dtype != np.float64:
            raise StateError(
                f"out must be a float64 array of shape ({self.n_features},), "
                f"got {out.dtype} {out.shape}"
            )
        self._axis(x[0], self._cx, self._wx, self._gx)
        if self.t_support:
            self._compact_axis(x[1], self._ct, self._wt, self._gt)
        else:
            self._axis(x[1], self._ct, self._wt, self._gt)
        np.outer(self._gx, self._gt, out=out.reshape(self.shape))
        return out

    def _axis(self, v: float, c: np.ndarray, w: float, buf: np.ndarray) -> None:
        """One axis' Gaussians at v into buf; normalised (max-shifted) when requested."""
        np.subtract(v, c, out=buf)
        buf /= w
        np.square(buf, out=buf)
        buf *= -0.5
        if self.normalized:
            buf -= buf.max()
            np.exp(buf, out=buf)
            buf /= buf.sum()
        else:
            np.exp(buf, out=buf)

    def _compact_axis(self, v: float, c: np.ndarray, w: float, buf: np.ndarray) -> None:
        """The cut and shifted Gaussians of the time axis at v into buf (unnormalised)."""
        np.subtract(v, c, out=buf)
        buf /= w
        np.square(buf, out=buf)
        outside = buf >= self._z2_max
        buf *= -0.5
        np.exp(buf, out=buf)
        buf -= self._cut
        buf[outside] = 0.0
        np.maximum(buf, 0.0, out=buf)

    def batch(self, X: np.ndarray) -> np.ndarray:
        """Features at many states: X (N, 2) [box units, s] -> Phi (N, n_features)."""
        X = np.asarray(X, dtype=float)
        if X.ndim != 2 or X.shape[1] != 2:
            raise StateError(f"states must have shape (N, 2), got shape {X.shape}")
        if not np.isfinite(X).all():
            raise StateError("states must be finite")
        ex = -0.5 * ((X[:, :1] - self._cx[None, :]) / self._wx) ** 2
        zt2 = ((X[:, 1:] - self._ct[None, :]) / self._wt) ** 2
        et = -0.5 * zt2
        if self.t_support:
            gt = np.where(zt2 >= self._z2_max, 0.0, np.maximum(np.exp(et) - self._cut, 0.0))
            gx = np.exp(ex)
        elif self.normalized:
            gx = np.exp(ex - ex.max(axis=1, keepdims=True))
            gx /= gx.sum(axis=1, keepdims=True)
            gt = np.exp(et - et.max(axis=1, keepdims=True))
            gt /= gt.sum(axis=1, keepdims=True)
        else:
            gx, gt = np.exp(ex), np.exp(et)
        return (gx[:, :, None] * gt[:, None, :]).reshape(X.shape[0], self.n_features)

    def __repr__(self) -> str:
        return (
            f"GaussianBasis(shape={self.shape}, x=[{self._cx[0]}, {self._cx[-1]}], "
            f"t=[{self._ct[0]}, {self._ct[-1]}], widths=({self._wx:.4g}, {self._wt:.4g}), "
            f"normalized={self.normalized}"
            + (f", t_support={self.t_support}" if self.t_support else "")
            + ")"
        )


class AffineStateScaler:
    """Linear map of the CoM x position [m] onto the basis box units (and back).

    ``x_range_m = (lo, hi)`` [m] maps onto ``box = (b_lo, b_hi)`` (default the paper's -1..0):
    ``u = b_lo + (x - lo) * (b_hi - b_lo) / (hi - lo)``. Values outside the range map outside the
    box (no clipping); the normalised basis extends its edge features there. Time is not scaled:
    the paper's t axis is already in seconds.
    """

    def __init__(
        self,
        x_range_m: tuple[float, float],
        box: tuple[float, float] = (-1.0, 0.0),
    ) -> None:
        """Build the map; both ranges need low < high and finite ends."""
        for name, (lo, hi) in (("x_range_m", x_range_m), ("box", box)):
            if not (np.isfinite(lo) and np.isfinite(hi) and lo < hi):
                raise LearnConfigError(
                    f"AffineStateScaler.{name} = {(lo, hi)!r} is out of range: "
                    "allowed is (low, high) with finite low < high",
                    field=name,
                    value=(lo, hi),
                )
        self.x_range_m = (float(x_range_m[0]), float(x_range_m[1]))
        self.box = (float(box[0]), float(box[1]))
        self._gain = (self.box[1] - self.box[0]) / (self.x_range_m[1] - self.x_range_m[0])

    def to_box(self, x_m: float) -> float:
        """CoM x [m] -> s_x [box units]."""
        return self.box[0] + (float(x_m) - self.x_range_m[0]) * self._gain

    def to_metres(self, s_x: float) -> float:
        """s_x [box units] -> CoM x [m]."""
        return self.x_range_m[0] + (float(s_x) - self.box[0]) / self._gain

    def state(self, x_m: float, t_s: float) -> np.ndarray:
        """Learner state (2,) = (s_x [box units], t [s]) from CoM x [m] and time [s]."""
        return np.array([self.to_box(x_m), float(t_s)])

    def __repr__(self) -> str:
        return f"AffineStateScaler(x_range_m={self.x_range_m}, box={self.box})"
