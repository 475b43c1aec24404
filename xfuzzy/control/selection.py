"""Picking the controller to keep from a trained swarm, and training on until one passes.

The candidates are the archive members, then every particle's personal best (a pressured archive can
hold very few members; indices past the archive in ``training.json`` are personal bests), ranked by
survival (f1), then by f2n + f3n (smooth and close). The top ``verify_candidates`` are driven again
for a full episode from every **verification start**: the world file's, the random ones training
used, and ``validation_starts`` more per world that neither the objectives nor the evaluation use
(:func:`verification_starts`). A candidate is **verified** when it survives them all and meets the
interpretability targets on each (factor 1); of the verified ones the one whose decisions the most
rules own is kept; without one, the survivor of every start nearest to the targets; without a
survivor, the largest mean of survival x interpretability factor.

:class:`Rounds` is the optimiser's ``more``: it verifies once the swarm has run its planned
generations and after every ``extend_by`` more, and the swarm trains on while no candidate is
verified, up to ``max_generations`` (:class:`xfuzzy.control.train.FNNTrainConfig`).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import TYPE_CHECKING, Any

import numpy as np

from sim2d import World
from sim2d.starts import wall_poses
from xfuzzy.control.rollout import InputSource, RolloutConfig, as_worlds, merge_results, rollout, start_set
from xfuzzy.fuzzy.tsk import TSK

if TYPE_CHECKING:
    from xfuzzy.control.train import FNNTrainConfig


def rank_archive(objectives: np.ndarray) -> np.ndarray:
    """Order of archive members (K, 3) by survival, then by smoothness + closeness (best first)."""
    obj = np.asarray(objectives)
    return np.lexsort((-(obj[:, 1] + obj[:, 2]), -obj[:, 0]))


#: Seed offset of the validation starts (other poses than training's, ``start_seed``, and the
#: evaluation's held-out ones, ``xfuzzy.control.evaluate.HELD_OUT_SEED_OFFSET``).
VALIDATION_SEED_OFFSET = 52_361


def verification_starts(world: World, config: FNNTrainConfig) -> np.ndarray:
    """The start poses a candidate must survive in ``world`` (K, 3): every start pose of the world
    file, the random ones training used and ``validation_starts`` more that neither the objectives
    nor the evaluation use."""
    r = config.rollout
    starts = start_set(world, len(world.start_poses), r.random_starts, r.start_seed, r.sim)
    if config.validation_starts:
        seed = r.start_seed + VALIDATION_SEED_OFFSET
        starts = np.concatenate([starts, wall_poses(world, config.validation_starts, seed, config=r.sim)])
    return starts


def _verification_rollouts(
    swarm: TSK, world: World | Sequence[World], source: InputSource, config: FNNTrainConfig
) -> Any:
    """The candidates driven from every verification start of every world (never an evaluation's
    held-out starts), merged into one result."""
    r = config.rollout
    results = []
    for w in as_worlds(world):
        all_starts = verification_starts(w, config)
        verify = RolloutConfig(
            max_steps=config.verify_steps,
            n_starts=len(all_starts),
            objectives=r.objectives,
            sim=r.sim,
            pressure=r.pressure,
        )
        results.append(rollout(swarm, w, source, verify, starts=all_starts))
    return merge_results(results)


def select_controller(
    positions: np.ndarray,
    objectives: np.ndarray,
    world: World | Sequence[World],
    source: InputSource,
    config: FNNTrainConfig,
) -> tuple[int, list[dict[str, Any]]]:
    """Pick the archive member to keep (see the module docstring); returns its index and the checks."""
    order = rank_archive(objectives)[: config.verify_candidates]
    r = config.rollout
    swarm = TSK.from_particles(
        positions[order], shoulders=config.shoulders, input_range=config.input_range, order=config.order
    )
    res = _verification_rollouts(swarm, world, source, config)
    r_cfg = r
    own = r_cfg.pressure.ownership_factor(res.owning(r_cfg.pressure.owning_share))
    missed = [
        r_cfg.pressure.missed(res.coverage[r], res.swing_rate[r], res.mean_abs_change[r], res.following[r])
        | ({"owning": 1} if own[r] < 1.0 else {})
        for r in range(len(order))
    ]
    checks = [
        {
            "archive_index": int(i),
            "steps": res.steps[r].tolist(),
            "survived_all": bool(np.all(res.steps[r] >= config.verify_steps)),
            "meets_interpretability": bool(np.all(res.pressure[r] >= 1.0) and own[r] >= 1.0),
            "interpretability_factor": float(np.mean(res.pressure[r]) * own[r]),
            "coverage": res.coverage[r].tolist(),
            "scaled_survival": (res.steps[r] / config.verify_steps * res.pressure[r] * own[r]).tolist(),
            "swing_rate": res.swing_rate[r].tolist(),
            "mean_abs_change": res.mean_abs_change[r].tolist(),
            "following": res.following[r].tolist(),
            "missed": missed[r],  # the targets its episodes missed, by name, with the number of episodes
            "owning_rules": int(res.owning(r_cfg.pressure.owning_share)[r]),
            "normalised": res.mean_normalised[r].tolist(),
        }
        for r, i in enumerate(order)
    ]
    verified = [c for c in checks if c["survived_all"] and c["meets_interpretability"]]
    if verified:  # the most rules that own decisions, then the rank (max keeps the first of equals)
        return max(verified, key=lambda c: c["owning_rules"])["archive_index"], checks
    survivors = [c for c in checks if c["survived_all"]]
    if survivors:  # the nearest to the interpretability targets, then the most rules owning decisions
        best_survivor = max(survivors, key=lambda c: (round(c["interpretability_factor"], 3), c["owning_rules"]))
        return best_survivor["archive_index"], checks
    # none survives every start: the most of survival and interpretability together (what training maximised)
    best = max(
        range(len(checks)), key=lambda r: (float(np.mean(checks[r]["scaled_survival"])), checks[r]["normalised"][2])
    )
    return checks[best]["archive_index"], checks


class Rounds:
    """The optimiser's ``more``: verify the candidates once the swarm has run ``pso.n_generations``
    and after every ``extend_by`` more, and train on while none is verified (it survives every
    verification start and meets the interpretability targets on each) and the cap allows.

    Verification happens at generations ``n_generations + j * extend_by`` only, so a run resumed
    between two of them ends where an uninterrupted one does.
    """

    def __init__(self, worlds: Sequence[World], source: InputSource, cfg: FNNTrainConfig) -> None:
        self.worlds, self.source, self.cfg = worlds, source, cfg
        self.rounds: list[dict[str, Any]] = []
        self._last: tuple[int, tuple[TSK, int, np.ndarray, list[dict[str, Any]]]] | None = None

    def __call__(self, result: Any, generation: int) -> int:
        cfg = self.cfg
        past = generation - cfg.pso.n_generations
        if past % cfg.extend_by:  # resumed between two verifications: run to the next one
            return min(cfg.extend_by - past % cfg.extend_by, cfg.generation_cap - generation)
        if cfg.generation_cap <= cfg.pso.n_generations:
            return 0  # never extends: the one verification comes in final()
        chosen = self._verify(result, generation)
        status = verified_status(chosen[3], chosen[1])
        self.rounds.append({"generation": generation, "status": status})
        if status == "verified" or generation >= cfg.generation_cap:
            return 0
        return min(cfg.extend_by, cfg.generation_cap - generation)

    def _verify(self, result: Any, generation: int) -> tuple[TSK, int, np.ndarray, list[dict[str, Any]]]:
        if self._last is None or self._last[0] != generation:
            self._last = (generation, choose(result, self.worlds, self.source, self.cfg))
        return self._last[1]

    def final(self, result: Any) -> tuple[TSK, int, np.ndarray, list[dict[str, Any]]]:
        """The chosen controller of the last generation (verified once more only if not yet)."""
        generation = len(result.history.s_metric) - 1
        return self._verify(result, generation)

    def record(self, cfg: FNNTrainConfig) -> dict[str, Any]:
        """What ``training.json`` keeps of the generations: the budget, the cap, each verification."""
        assert self._last is not None
        generation, (_, chosen, _, checks) = self._last
        status = verified_status(checks, chosen)
        return {
            "planned": cfg.pso.n_generations,
            "cap": cfg.generation_cap,
            "used": generation,
            "extend_by": cfg.extend_by,
            "verifications": self.rounds,
            "status": status,
            "cap_hit_unverified": status != "verified",
        }


def unverified_warning(training: dict[str, Any], label: str) -> str | None:
    """The warning a training run's summary calls for: its cap reached without a verified candidate."""
    g = training.get("generations") or {}
    if not g.get("cap_hit_unverified"):
        return None
    kept = (training.get("chosen") or {}).get("archive_index")
    checks = [c for c in training.get("verification") or [] if c.get("archive_index") == kept]
    missed = checks[0].get("missed") if checks else None
    n = len(checks[0].get("steps", [])) if checks else 0
    said = f"; it missed {', '.join(f'{k} on {v} of {n} episodes' for k, v in missed.items())}" if missed else ""
    return (
        f"warning: {label}: no candidate passed the verification within the cap of {g.get('cap')} generations "
        f"({g.get('status')}); the controller kept is the best unverified one{said}"
    )


#: What the chosen candidate passed: all checks, survival alone, or neither (the fallback).
VERIFIED_STATUSES = ("verified", "survives, interpretability targets missed", "unverified")


def verified_status(checks: Sequence[dict[str, Any]], chosen: int) -> str:
    """One of :data:`VERIFIED_STATUSES` for the candidate ``chosen`` among the ``checks``."""
    c = next(c for c in checks if c["archive_index"] == chosen)
    if c["survived_all"]:
        return VERIFIED_STATUSES[0] if c["meets_interpretability"] else VERIFIED_STATUSES[1]
    return VERIFIED_STATUSES[2]


def choose(
    result: Any, worlds: Sequence[World], source: InputSource, cfg: FNNTrainConfig
) -> tuple[TSK, int, np.ndarray, list[dict[str, Any]]]:
    """The controller :func:`select_controller` keeps from the archive and personal bests: (controller,
    its candidate index, its objectives, the verification of every candidate)."""
    pool_x, pool_f = candidates(result)
    chosen, checks = select_controller(pool_x, pool_f, worlds, source, cfg)
    for c in checks:
        c["candidate"] = "archive" if c["archive_index"] < len(result.archive.positions) else "personal best"
    controller = TSK.from_particles(
        pool_x[chosen : chosen + 1], shoulders=cfg.shoulders, input_range=cfg.input_range, order=cfg.order
    ).controller(0)
    return controller, chosen, pool_f[chosen], checks


#: How :func:`select_controller` picks, as recorded in ``training.json``.
SELECTION_RULE = (
    "candidates: the archive, then the personal bests (indices past the archive); "
    "rank by f1, then f2n + f3n; of the top candidates that survive a full episode from every "
    "verification start (the world file's, training's random ones and the validation starts) and meet "
    "the interpretability targets on each, the one whose decisions the most rules own (then the best "
    "ranked), else the survivor of every start nearest to the targets (mean interpretability factor), else "
    "the largest mean survival x interpretability factor; training goes on past its planned generations "
    "while no candidate passes, up to its cap"
)


def candidates(result: Any) -> tuple[np.ndarray, np.ndarray]:
    """The archive, then the particles' personal bests not in it (a pressured archive can be tiny)."""
    pool_x, pool_f = result.archive.positions, result.archive.objectives
    if result.pbest_positions is not None and result.pbest_objectives is not None:
        pool_x = np.concatenate([pool_x, result.pbest_positions])
        pool_f = np.concatenate([pool_f, result.pbest_objectives])
        _, first = np.unique(pool_x, axis=0, return_index=True)
        keep = np.sort(first)
        pool_x, pool_f = pool_x[keep], pool_f[keep]
    return pool_x, pool_f
