"""The consensus variables Φ of the paper (section IV-C) and their residuals.

Φ gathers, over the whole horizon of N intervals, the quantities that the centroidal and
the whole-body problems must agree on (equations (3b)-(3d), residuals (7a)-(7c)):

- ``com`` (N+1, 3) [m, world]: c, or CoM(q) on the whole-body side (3b);
- ``momentum`` (N+1, 6) [kg m/s; kg m²/s, world axes, about the CoM]: [m ċ; L],
  or A_g(q) v on the whole-body side (3c);
- ``wrenches`` (N, 2, 6) [N; N m]: each sole's contact wrench λ [force; torque] at the
  sole frame origin in world-aligned axes, order [left, right]; zero on a swinging sole (3d).

Φ supports ``+`` and ``-`` element-wise (Algorithm 1 lines 3, 5-7) and the norms the
ADMM loop reports.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class ConsensusWeights:
    """Augmented-Lagrangian penalties ρ (section V-A): ρ_c = 1, ρ_m = 1e-2, ρ_λ = 1e-4."""

    com: float = 1.0
    momentum: float = 1e-2
    wrench: float = 1e-4


@dataclass(frozen=True)
class Consensus:
    """A trajectory of consensus variables Φ = (c, [m ċ; L], λ)."""

    com: np.ndarray
    momentum: np.ndarray
    wrenches: np.ndarray

    def __post_init__(self) -> None:
        n = self.com.shape[0] - 1
        if self.com.shape != (n + 1, 3) or self.momentum.shape != (n + 1, 6) \
                or self.wrenches.shape != (n, 2, 6):
            raise ValueError(
                "consensus shapes must be com (N+1, 3), momentum (N+1, 6), wrenches (N, 2, 6); "
                f"got {self.com.shape}, {self.momentum.shape}, {self.wrenches.shape}"
            )

    @property
    def n_knots(self) -> int:
        return self.com.shape[0] - 1

    @classmethod
    def zeros(cls, n_knots: int) -> "Consensus":
        return cls(np.zeros((n_knots + 1, 3)), np.zeros((n_knots + 1, 6)), np.zeros((n_knots, 2, 6)))

    def __add__(self, other: "Consensus") -> "Consensus":
        return Consensus(self.com + other.com, self.momentum + other.momentum,
                         self.wrenches + other.wrenches)

    def __sub__(self, other: "Consensus") -> "Consensus":
        return Consensus(self.com - other.com, self.momentum - other.momentum,
                         self.wrenches - other.wrenches)

    def part_norms(self, weights: ConsensusWeights, dt: float) -> np.ndarray:
        """(3,): sqrt(Σ_k dt ρ_i ‖x_i,k‖²) of the CoM, momentum and wrench parts (ρ = ``weights``,
        time step ``dt`` [s]): each part's share of the norm of the ADMM penalty term (8)."""
        return np.sqrt(dt * np.array([weights.com * np.sum(self.com ** 2),
                                      weights.momentum * np.sum(self.momentum ** 2),
                                      weights.wrench * np.sum(self.wrenches ** 2)]))

    def scaled_norm(self, weights: ConsensusWeights, dt: float) -> float:
        """sqrt(Σ_k dt ρ ‖r_k‖²) over the three parts: the norm of the ADMM penalty term (8) on
        this residual (the Euclidean norm of :meth:`part_norms`)."""
        return float(np.linalg.norm(self.part_norms(weights, dt)))

    def stats(self) -> dict[str, float]:
        """Max and RMS over time of each part's pointwise norm, in physical units."""
        parts = {
            "com": np.linalg.norm(self.com, axis=1),
            "linear_momentum": np.linalg.norm(self.momentum[:, :3], axis=1),
            "angular_momentum": np.linalg.norm(self.momentum[:, 3:], axis=1),
            "force": np.linalg.norm(self.wrenches[:, :, :3], axis=2).ravel(),
            "torque": np.linalg.norm(self.wrenches[:, :, 3:], axis=2).ravel(),
        }
        out = {}
        for name, values in parts.items():
            out[f"{name}_max"] = float(np.max(values))
            out[f"{name}_rms"] = float(np.sqrt(np.mean(values ** 2)))
        return out

    def copy(self) -> "Consensus":
        return Consensus(self.com.copy(), self.momentum.copy(), self.wrenches.copy())
