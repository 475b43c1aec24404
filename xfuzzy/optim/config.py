"""The settings of MO-VBPSO (:class:`PSOConfig`) and Clerc's constriction factor they derive."""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Literal

MODES = ("multi", "single")


def constriction(phi: float) -> float:
    """Clerc's constriction factor ``2 / |2 - phi - sqrt(phi^2 - 4 phi)|`` for ``phi > 4``.

    >>> round(constriction(4.1), 4)
    0.7298
    """
    if phi <= 4.0:
        raise ValueError(f"constriction: phi = phi1 + phi2 must be > 4, got {phi}")
    return 2.0 / abs(2.0 - phi - math.sqrt(phi * phi - 4.0 * phi))


@dataclass(frozen=True)
class PSOConfig:
    """Settings of MO-VBPSO; the defaults follow the lab controller where it gives a value.

    Measured on ZDT1 and DTLZ2 (benchmarks/bench_optimizers_zdt.py, 10,050 evaluations): Clerc's
    phi1 = phi2 = 2.05 (chi = 0.730) keeps the swarm too energetic to converge (HV ratio 0.17 and
    0.72), phi1 = phi2 = 2.3 (chi = 0.469) reaches 0.92 and 0.93; 2.5 (chi = 0.382) collapses early
    on ZDT1.

    >>> config = PSOConfig(n_particles=20)
    >>> round(config.chi, 4), config.n_evaluations
    (0.7298, 4020)
    """

    n_particles: int = 50  # P, swarm size (one simulator episode per particle and generation)
    n_generations: int = 200  # T, update steps after the initial evaluation
    phi1: float = 2.05  # cognitive acceleration (towards pbest)
    phi2: float = 2.05  # social acceleration (towards the leader)
    velocity_clamp: float = 0.5  # |v_d| <= velocity_clamp * (upper_d - lower_d)
    initial_velocity: float = 0.0  # v0 ~ U(-a, a) * range with a = initial_velocity; 0: v0 = 0
    archive_capacity: int = 100  # most non-dominated points kept
    vibration_probability: float = 0.1  # p, chance per particle and generation to vibrate
    vibration_weight: float = 0.5  # g in v <- (1 - g) v + g r (our choice: the draft gives none)
    vibration_floor: float = 0.1  # lowest amplitude factor max(exp(-t^2/T^2), floor)
    vibration_scale: float = 0.8  # r spans scale * [-delta, delta]
    mode: Literal["multi", "single"] = "multi"  # archive leaders, or classic gbest on a scalar fitness

    def __post_init__(self) -> None:
        checks = {
            "n_particles": self.n_particles >= 1,
            "n_generations": self.n_generations >= 0,
            "phi1": self.phi1 >= 0,
            "phi2": self.phi2 >= 0,
            "velocity_clamp": self.velocity_clamp > 0,
            "initial_velocity": self.initial_velocity >= 0,
            "archive_capacity": self.archive_capacity >= 1,
            "vibration_probability": 0 <= self.vibration_probability <= 1,
            "vibration_weight": 0 <= self.vibration_weight <= 1,
            "vibration_floor": 0 <= self.vibration_floor <= 1,
            "vibration_scale": self.vibration_scale >= 0,
            "mode": self.mode in MODES,
        }
        for name, ok in checks.items():
            if not ok:
                raise ValueError(f"PSOConfig.{name}: invalid value {getattr(self, name)!r}")
        if self.phi <= 4:
            raise ValueError(f"PSOConfig: phi1 + phi2 must be > 4 for the constriction factor, got {self.phi}")

    @property
    def phi(self) -> float:
        """Total acceleration phi1 + phi2."""
        return self.phi1 + self.phi2

    @property
    def chi(self) -> float:
        """Constriction factor of phi (about 0.7298 for the defaults)."""
        return constriction(self.phi)

    @property
    def n_evaluations(self) -> int:
        """Objective evaluations of a full run: P * (T + 1)."""
        return self.n_particles * (self.n_generations + 1)
