"""The three wall-following objectives of the paper (eqs. 10-12), all maximised.

- f1 = Tc, the control steps survived (eq. 10);
- f2 = sum_t Tc / |(SN1/SN3 + SN2/SN4) / 2 - 1|, large when the robot runs parallel to the wall (eq. 11);
- f3 = sum_t Tc / |SN2 - target|, large when it keeps close to the wall (eq. 12).

SN1..SN4 come from the auxiliary training sensor. Both sums divide by values that reach 0; the
guarded form divides by ``max(|x|, eps)`` instead (each step then contributes at most ``Tc / eps``),
the exact paper form (``guard=False``) divides by ``|x|`` and may be infinite. Because Tc multiplies
every term, f2 and f3 grow like Tc squared; the normalised forms divide the guarded values by their
largest possible value ``T_max^2 / eps``, giving numbers in [0, 1] with the same order:

    f1n = Tc / T_max,   f2n = f2 * eps_smooth / T_max^2,   f3n = f3 * eps_close / T_max^2.

The paper's closeness target (0.2 m) cannot hold for a robot whose collision threshold is 0.5 m
(measured from its centre), so the target here is 0.8 m, the wall distance the sectors of a robot
running 0.8 m from a straight wall read; every number is a parameter.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class ObjectiveConfig:
    """Parameters of f1..f3."""

    target: float = 0.8  # m, the SN2 reading f3 rewards (paper: 0.2, see the module docstring)
    eps_smooth: float = 0.05  # guard of f2's denominator (a ratio error of 5% counts as perfect)
    eps_close: float = 0.05  # m, guard of f3's denominator
    guard: bool = True  # False: the exact paper form (division by |x|, may be infinite)


def step_terms(aux: np.ndarray, cfg: ObjectiveConfig) -> tuple[np.ndarray, np.ndarray]:
    """Per-step reciprocal terms of f2 and f3 for auxiliary readings (N, 4): each (N,).

    >>> a, b = step_terms(np.array([[1.0, 0.85, 1.0, 0.85]]), ObjectiveConfig())
    >>> float(a[0]), round(float(b[0]), 6)
    (20.0, 20.0)
    """
    sn1, sn2, sn3, sn4 = aux[:, 0], aux[:, 1], aux[:, 2], aux[:, 3]
    with np.errstate(divide="ignore", invalid="ignore"):
        parallel = np.abs(0.5 * (sn1 / sn3 + sn2 / sn4) - 1.0)
        close = np.abs(sn2 - cfg.target)
        if cfg.guard:
            return 1.0 / np.maximum(parallel, cfg.eps_smooth), 1.0 / np.maximum(close, cfg.eps_close)
        return 1.0 / parallel, 1.0 / close


class ObjectiveAccumulator:
    """Adds up f1..f3 of N robots step by step (a robot's terms stop when it fails).

    Args:
        n: number of robots.
        cfg: objective parameters.
    """

    def __init__(self, n: int, cfg: ObjectiveConfig | None = None) -> None:
        self.cfg = cfg or ObjectiveConfig()
        self.steps = np.zeros(n, dtype=np.int64)
        self.sum_parallel = np.zeros(n)
        self.sum_close = np.zeros(n)

    def add(self, aux: np.ndarray, running: np.ndarray) -> None:
        """Count one step for the robots ``running`` (N,) bool, with their readings ``aux`` (N, 4)."""
        a, b = step_terms(aux, self.cfg)
        self.steps += running
        self.sum_parallel += np.where(running, a, 0.0)
        self.sum_close += np.where(running, b, 0.0)

    def raw(self) -> np.ndarray:
        """(N, 3): f1 = Tc, f2 = Tc * sum 1/|...|, f3 = Tc * sum 1/|SN2 - target| (eqs. 10-12)."""
        tc = self.steps.astype(float)
        return np.stack([tc, tc * self.sum_parallel, tc * self.sum_close], axis=1)

    def normalised(self, max_steps: int) -> np.ndarray:
        """(N, 3) in [0, 1] for the guarded form (see the module docstring)."""
        return normalise(self.raw(), max_steps, self.cfg)


def normalise(raw: np.ndarray, max_steps: int, cfg: ObjectiveConfig) -> np.ndarray:
    """Map raw guarded objectives (N, 3) to [0, 1]: divide by their largest possible values."""
    t2 = float(max_steps) ** 2
    scale = np.array([1.0 / max_steps, cfg.eps_smooth / t2, cfg.eps_close / t2])
    return np.asarray(raw) * scale


@dataclass(frozen=True)
class InterpretabilityPressure:
    """Scales a particle's objectives down where its rule base does not describe what it does.

    The smoothness and closeness objectives (f2, f3; f1 too with ``scale_survival``) of an episode are
    multiplied by ``min(1, coverage / coverage_target) * min(1, swing_target / swing_rate) *
    min(1, change_target / mean_abs_change) * min(1, following / following_target)``, measured on the
    particle's own visited inputs and commands (``xfuzzy.fuzzy.interpretability``). A controller that
    meets all three targets keeps its objectives; one whose rules do not fire on the inputs it visits
    (the nearest-prototype regime) or whose command chatters loses in proportion. Scaling rather than
    a constraint keeps the three-objective front and gives the swarm a gradient towards the targets;
    it is the variant measured best in the coverage probe (``docs/method.md``, "Interpretability
    pressure"). The defaults ask the strongest rule to fire at 0.5 on 60% of the visited inputs: at
    0.1 and 95% (the first defaults) one catch-all rule fired weakly on almost every step.
    ``enabled=False`` gives the paper's unscaled objectives. Survival (f1) is not scaled
    (``scale_survival=False``): scaled, a controller that crashed half-way with well-fired rules scored
    like one that survived with half of them, and on one seed of the lidar baseline no candidate of 36
    generations survived every start. With survival unscaled a controller can survive by keeping 2 m
    off the wall; ``following`` is the share of the episode's steps on which the lidar's S1 lies in the
    following band (``control/following``; the lidar, like the auxiliary sensor, is read in training
    only, never by a hybrid's rules). Rule ownership (``owning_target``) is off by default: as a factor
    it gave rule bases that chatter (``docs/method.md``).
    """

    enabled: bool = True
    coverage_eps: float = 0.5  # raw firing strength the strongest rule must reach (was 0.1: rules fired weakly)
    coverage_target: float = 0.6  # share of visited inputs that must be covered (0.8 drifted off the wall)
    swing_target: float = 0.05  # swings across +-0.1 rad/s per step, at most
    change_target: float = 0.2  # rad/s, mean |u_t - u_{t-1}| per step, at most
    scale_survival: bool = False  # scale f1 too (the first form); False: survival stays the plain step count
    following_target: float = 0.9  # share of steps with S1 in the following band (control/following), 0: off
    combine: str = "product"  # how the factors combine: "product", or "geometric" (their geometric mean)
    owning_target: int = 0  # rules that must each be the strongest on >= owning_share of the steps (0: off)
    owning_share: float = 0.05  # share of a controller's decisions (all its episodes) a rule must be the strongest on

    def __post_init__(self) -> None:
        if not (0.0 < self.coverage_eps <= 1.0 and 0.0 < self.coverage_target <= 1.0):
            raise ValueError("InterpretabilityPressure: coverage_eps and coverage_target must lie in (0, 1]")
        if not (self.swing_target > 0 and self.change_target > 0 and math.isfinite(self.change_target)):
            raise ValueError("InterpretabilityPressure: swing_target and change_target must be positive")
        if isinstance(self.owning_target, bool) or not isinstance(self.owning_target, int) or self.owning_target < 0:
            raise ValueError(
                f"InterpretabilityPressure: owning_target must be a rule count >= 0, got {self.owning_target!r}"
            )
        if not 0.0 <= self.following_target <= 1.0:
            raise ValueError(
                f"InterpretabilityPressure: following_target must lie in [0, 1], got {self.following_target!r}"
            )
        if self.combine not in ("product", "geometric"):
            raise ValueError(
                f"InterpretabilityPressure: combine: expected 'product' or 'geometric', got {self.combine!r}"
            )
        if not 0.0 < self.owning_share <= 1.0:
            raise ValueError(f"InterpretabilityPressure: owning_share must lie in (0, 1], got {self.owning_share!r}")

    def ownership_factor(self, owning: np.ndarray) -> np.ndarray:
        """The rule-ownership factor of each controller: ``min(1, (owning + 1) / (k + 1))`` for
        ``owning_target`` k > 0, where ``owning`` counts the rules that were the strongest on at least
        ``owning_share`` of the controller's decisions over all its episodes (one catch-all rule keeps
        2 / (k + 1) of its objectives, not nothing); 1 when off or disabled.

        >>> InterpretabilityPressure(owning_target=3).ownership_factor(np.array([1, 2, 4])).tolist()
        [0.5, 0.75, 1.0]
        """
        own = np.asarray(owning, dtype=np.float64)
        if not (self.enabled and self.owning_target):
            return np.ones_like(own)
        return np.asarray(np.minimum(1.0, (own + 1.0) / (self.owning_target + 1.0)))

    def missed(
        self,
        coverage: np.ndarray,
        swing_rate: np.ndarray,
        mean_abs_change: np.ndarray,
        following: np.ndarray,
    ) -> dict[str, int]:
        """How many episodes miss each target :meth:`factor` scales by (its factor below 1), by name;
        targets every episode meets are left out. Empty when disabled.

        >>> p = InterpretabilityPressure()
        >>> p.missed(np.array([0.9, 0.3]), np.array([0.0, 0.1]), np.array([0.1, 0.1]), np.array([0.95, 0.5]))
        {'coverage': 1, 'swings': 1, 'following': 1}
        """
        if not self.enabled:
            return {}
        misses = {
            "coverage": np.asarray(coverage) < self.coverage_target,
            "swings": np.asarray(swing_rate) > self.swing_target,
            "change": np.asarray(mean_abs_change) > self.change_target,
            "following": np.asarray(following) < self.following_target,
        }
        return {name: int(m.sum()) for name, m in misses.items() if m.any()}

    def factor(
        self,
        coverage: np.ndarray,
        swing_rate: np.ndarray,
        mean_abs_change: np.ndarray,
        following: np.ndarray | None = None,
    ) -> np.ndarray:
        """The scale factor in (0, 1] of each episode (same shape as the inputs); 1 when disabled.

        ``following``: each episode's share of steps with the side wall in the following band; with
        ``following_target`` above 0 the factor also holds ``min(1, following / following_target)``.

        >>> p = InterpretabilityPressure(coverage_eps=0.1, coverage_target=0.95)
        >>> p.factor(np.array([1.0, 0.475, 1.0]), np.array([0.0, 0.0, 0.1]), np.array([0.1, 0.1, 0.4])).tolist()
        [1.0, 0.5, 0.25]
        """
        cov = np.asarray(coverage, dtype=np.float64)
        if not self.enabled:
            return np.ones_like(cov)
        f_cov = np.minimum(1.0, cov / self.coverage_target)
        f_swing = np.minimum(1.0, self.swing_target / np.maximum(np.asarray(swing_rate, dtype=np.float64), 1e-12))
        f_change = np.minimum(
            1.0, self.change_target / np.maximum(np.asarray(mean_abs_change, dtype=np.float64), 1e-12)
        )
        f = f_cov * f_swing * f_change
        k = 3
        if self.following_target and following is not None:
            f = f * np.minimum(1.0, np.asarray(following, dtype=np.float64) / self.following_target)
            k += 1
        return np.asarray(f ** (1.0 / k) if self.combine == "geometric" else f)
