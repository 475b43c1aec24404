"""Training a TSK wall follower with MO-VBPSO, from the lidar or from any other input source.

Writes, in the output folder:

- ``bundle/``: the chosen controller (model.json, weights.safetensors, rules.fll, rules.fis);
- ``archive.npz``: the final archive (positions (K, 90), normalised objectives (K, 3));
- ``history.json``: per generation the s-metric, archive size, best objectives, evaluations;
- (the figures ``s_metric.png`` and ``pareto.png`` are drawn from these files by
  ``reports.training.training_figures``, which the CLI and the demo call: learning code draws none);
- ``training.json``: every parameter, the seed, the selection and its verification;
- ``checkpoint.npz`` while running (``resume=True`` continues from it).

**Input universe.** ``input_mode="saturate"`` (the default) clamps every input to [0, lidar range]
(3 m): the sentinel 10 of an out-of-range sector reaches the rules as 3 m, so the inputs are
continuous in the distance and the rules (centres in [0, 3] m, widths in [0.3, 1.5] m) can cover
them. ``input_mode="sentinel"`` is the paper's form (unclamped, centres [0, 5], widths [0.3, 1]).

**Interpretability pressure.** Each episode's objectives are scaled by the factor of
:class:`~xfuzzy.control.objectives.InterpretabilityPressure` (coverage of the visited inputs, swings
and changes of the command), so the swarm is pushed towards rule bases that fire on what they see.

**Picking one controller from the Pareto front.** The candidates are the archive members, then every
particle's personal best (a pressured archive can hold very few members; indices past the archive in
``training.json`` are personal bests). They are ranked by survival (f1), then by
f2n + f3n (smooth and close). The top candidates are driven again for a full episode from every start
pose of the world file and every random start training used (none of the held-out evaluation starts);
the chosen controller is the first that survives them all and meets the
interpretability targets on every start (factor 1), else the first that survives them all, else the
one with the largest mean of survival times interpretability factor (the pressured f1 training
maximised; plain survival picked rule bases whose rules fire on a quarter of what they see). The
s-metric is the hypervolume of the normalised objectives (bounds [0, 1], reference point 1.1 after
the conversion to minimisation; ``xfuzzy.optim.indicators``).
"""

from __future__ import annotations

import json
import time
from collections.abc import Callable, Iterator, Sequence
from contextlib import contextmanager
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from sim2d import World
from sim2d.config import EPISODE_STEPS
from xfuzzy.bundle import save_bundle, write_json_atomic
from xfuzzy.control.rollout import (
    InputSource,
    LidarInput,
    RolloutConfig,
    WallFollowProblem,
    as_worlds,
    merge_results,
    rollout,
    start_set,
)
from xfuzzy.fuzzy.tsk import SENTINEL_UNIVERSE, TSK, ParticleBounds
from xfuzzy.optim.indicators import Normalization
from xfuzzy.optim.movbpso import MOVBPSO, GenerationInfo, PSOConfig, write_npz_atomically
from xfuzzy.progress import Progress, notify, shows_bar

OBJECTIVE_NAMES = ("f1n survival", "f2n smoothness", "f3n closeness")
#: The fixed normalisation of the s-metric: every normalised objective lies in [0, 1].
UNIT_NORMALIZATION = Normalization([0.0, 0.0, 0.0], [1.0, 1.0, 1.0])

#: The ways the fuzzy inputs can be mapped (module doc); the first is the default.
INPUT_MODES = ("saturate", "sentinel")
#: Bounds of the trainable parameters per input mode.
MODE_BOUNDS = {
    "saturate": ParticleBounds(centres=(0.0, 3.0), widths=(0.3, 1.5)),
    "sentinel": ParticleBounds(),  # the lab's: centres [0, 5], widths [0.3, 1]
}


@dataclass(frozen=True)
class FNNTrainConfig:
    """Everything that defines a training run of the fuzzy controller."""

    pso: PSOConfig = field(default_factory=PSOConfig)
    rollout: RolloutConfig = field(default_factory=RolloutConfig)  # training episodes: their length and starts
    input_mode: str = INPUT_MODES[0]  # "saturate" (clamp to the lidar range) or "sentinel" (the paper's)
    bounds: ParticleBounds | None = None  # None: the input mode's bounds (MODE_BOUNDS)
    shoulders: bool = False
    verify_steps: int = EPISODE_STEPS  # episode length of the verification of candidates (not rollout.max_steps)
    verify_candidates: int = 10  # how many top archive members are verified

    def __post_init__(self) -> None:
        if self.input_mode not in INPUT_MODES:
            raise ValueError(f"input_mode: expected one of {INPUT_MODES}, got {self.input_mode!r}")

    @property
    def input_range(self) -> tuple[float, float] | None:
        """The universe the controller's inputs are clamped into (None: unclamped)."""
        return (0.0, float(self.rollout.sim.lidar.max_range)) if self.input_mode == "saturate" else None

    @property
    def particle_bounds(self) -> ParticleBounds:
        """The bounds of the trainable parameters."""
        return self.bounds if self.bounds is not None else MODE_BOUNDS[self.input_mode]


def budget_text(cfg: FNNTrainConfig, world: str) -> str:
    """A one-line description of what an s-metric curve was measured on (curves compare only when equal)."""
    r = cfg.rollout
    pressure = "interpretability pressure" if r.pressure.enabled else "no pressure"
    return (
        f"{world}: {r.max_steps}-step episodes from {r.n_starts} file + {r.random_starts} random starts "
        f"(seed {r.start_seed}), {cfg.pso.n_particles} particles, inputs {cfg.input_mode}, {pressure}"
    )


def rank_archive(objectives: np.ndarray) -> np.ndarray:
    """Order of archive members (K, 3) by survival, then by smoothness + closeness (best first)."""
    obj = np.asarray(objectives)
    return np.lexsort((-(obj[:, 1] + obj[:, 2]), -obj[:, 0]))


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
    swarm = TSK.from_particles(positions[order], shoulders=config.shoulders, input_range=config.input_range)
    results = []
    for w in as_worlds(world):
        # every start pose of the world file and the random ones training used (never held-out ones)
        all_starts = start_set(w, len(w.start_poses), r.random_starts, r.start_seed, r.sim)
        verify = RolloutConfig(
            max_steps=config.verify_steps,
            n_starts=len(all_starts),
            objectives=r.objectives,
            sim=r.sim,
            pressure=r.pressure,
        )
        results.append(rollout(swarm, w, source, verify, starts=all_starts))
    res = merge_results(results)
    checks = [
        {
            "archive_index": int(i),
            "steps": res.steps[r].tolist(),
            "survived_all": bool(np.all(res.steps[r] >= config.verify_steps)),
            "meets_interpretability": bool(np.all(res.pressure[r] >= 1.0)),
            "coverage": res.coverage[r].tolist(),
            "scaled_survival": (res.steps[r] / config.verify_steps * res.pressure[r]).tolist(),
            "swing_rate": res.swing_rate[r].tolist(),
            "mean_abs_change": res.mean_abs_change[r].tolist(),
            "normalised": res.mean_normalised[r].tolist(),
        }
        for r, i in enumerate(order)
    ]
    for wanted in (lambda c: c["survived_all"] and c["meets_interpretability"], lambda c: c["survived_all"]):
        for c in checks:
            if wanted(c):
                return c["archive_index"], checks
    # none survives every start: the most of survival and interpretability together (what training maximised)
    best = max(
        range(len(checks)), key=lambda r: (float(np.mean(checks[r]["scaled_survival"])), checks[r]["normalised"][2])
    )
    return checks[best]["archive_index"], checks


@contextmanager
def _generation_bar(
    progress: Progress[GenerationInfo], total: int, desc: str
) -> Iterator[Callable[[GenerationInfo], None] | None]:
    """The optimiser's callback for ``progress``: a bar (``True``), the caller's callable, or None."""
    if not progress:
        yield None
        return
    from tqdm import tqdm

    bar = tqdm(total=total, desc=desc, disable=not shows_bar(progress), leave=False)

    def callback(info: GenerationInfo) -> None:
        bar.update(1)
        bar.set_postfix(s_metric=f"{info.history.s_metric[-1]:.4f}", archive=len(info.archive))
        notify(progress, info)

    try:
        yield callback
    finally:
        bar.close()


def train_fnn(
    world: World | Sequence[World],
    out: str | Path,
    *,
    config: FNNTrainConfig | None = None,
    source: InputSource | None = None,
    seed: int = 0,
    resume: bool = False,
    initial: TSK | None = None,
    progress: Progress[GenerationInfo] = None,
    metadata: dict[str, Any] | None = None,
    package: Callable[[TSK], Any] | None = None,
    problem: Any = None,
) -> dict[str, Any]:
    """Train a TSK controller in ``world`` with MO-VBPSO and write the results to ``out``.

    Args:
        world: the training world, or several (every world gives the configured starts; the bundle
            records them all in ``metadata.trained_in_worlds``).
        out: output folder (created).
        config: PSO, rollout and selection settings.
        source: where the inputs come from (default the lidar).
        seed: seed of the optimiser.
        resume: continue from ``out/checkpoint.npz``.
        initial: a pretrained controller given to the first particle (the paper's generalisation
            experiment trains on in a new world from a pretrained controller); the bundle's
            model.json then records it under ``metadata.initialised_from`` (pass its name in
            ``metadata["initialised_from"]``; default "a given controller"). None: from scratch.
        progress: ``True``: a bar of the generations with the s-metric; a callable: called after every
            generation with its :class:`GenerationInfo` (:mod:`xfuzzy.progress`).
        metadata: extra fields stored in the bundle's model.json.
        package: turns the chosen TSK into the model saved in ``bundle/`` (the hybrid controller
            wraps it with its CNN); default: the TSK itself.
        problem: the objective function of the particles, instead of a local
            :class:`WallFollowProblem` (e.g. :class:`xfuzzy.control.distributed.DistributedProblem`);
            it must compute the same objectives.

    Returns the summary written to ``training.json``.
    """
    cfg = config or FNNTrainConfig()
    source = source or LidarInput()
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    worlds = as_worlds(world)
    names = [w.name for w in worlds]
    problem = problem or WallFollowProblem(
        worlds, source, cfg.rollout, shoulders=cfg.shoulders, input_range=cfg.input_range
    )
    opt = _optimiser(problem, cfg, seed, initial)
    t0 = time.perf_counter()
    with _generation_bar(progress, cfg.pso.n_generations + 1, f"train-fnn ({source.name})") as callback:
        result = opt.run(callback=callback, checkpoint=out / "checkpoint.npz", resume=resume)
    train_seconds = time.perf_counter() - t0
    positions, objectives = result.archive.positions, result.archive.objectives
    controller, chosen, chosen_f, checks = _choose(result, worlds, source, cfg)
    meta = _metadata(source.name, names, seed, cfg, chosen_f, metadata, initial is not None)
    _write_run(out, controller, package, meta, result, cfg, names)
    summary = {
        "world": "+".join(names),
        "worlds": names,
        "inputs": source.name,
        "seed": seed,
        "input_mode": cfg.input_mode,
        "input_range": None if cfg.input_range is None else list(cfg.input_range),
        "initialised_from": meta["initialised_from"],
        "config": _jsonable(asdict(cfg)),
        "train_seconds": round(train_seconds, 2),
        "episode_evaluations": int(problem.evaluations),
        "final_s_metric": float(result.history.s_metric[-1]),
        "archive_size": len(objectives),
        "chosen": {
            "archive_index": chosen,
            "candidate": "archive" if chosen < len(positions) else "personal best",
            "objectives": chosen_f.tolist(),
        },
        "verification": checks,
        "selection_rule": SELECTION_RULE,
    }
    write_json_atomic(out / "training.json", summary)
    return summary


def _optimiser(problem: Any, cfg: FNNTrainConfig, seed: int, initial: TSK | None) -> MOVBPSO:
    """MO-VBPSO over the particle bounds, ``initial`` (clipped into them) given to the first particle."""
    lower, upper = cfg.particle_bounds.arrays()
    init = None if initial is None else np.clip(initial.to_particles().reshape(1, -1), lower, upper)
    return MOVBPSO(problem, lower, upper, cfg.pso, seed=seed, normalization=UNIT_NORMALIZATION, initial_positions=init)


def _choose(
    result: Any, worlds: Sequence[World], source: InputSource, cfg: FNNTrainConfig
) -> tuple[TSK, int, np.ndarray, list[dict[str, Any]]]:
    """The controller :func:`select_controller` keeps from the archive and personal bests: (controller,
    its candidate index, its objectives, the verification of every candidate)."""
    pool_x, pool_f = _candidates(result)
    chosen, checks = select_controller(pool_x, pool_f, worlds, source, cfg)
    for c in checks:
        c["candidate"] = "archive" if c["archive_index"] < len(result.archive.positions) else "personal best"
    controller = TSK.from_particles(
        pool_x[chosen : chosen + 1], shoulders=cfg.shoulders, input_range=cfg.input_range
    ).controller(0)
    return controller, chosen, pool_f[chosen], checks


def _write_run(
    out: Path,
    controller: TSK,
    package: Callable[[TSK], Any] | None,
    meta: dict[str, Any],
    result: Any,
    cfg: FNNTrainConfig,
    names: Sequence[str],
) -> None:
    """``bundle/`` (the TSK with the sentinel universe, or the model ``package`` makes of it),
    ``archive.npz`` and ``history.json``."""
    if package is None:
        save_bundle(controller, out / "bundle", metadata=meta, input_range=SENTINEL_UNIVERSE)
    else:
        save_bundle(package(controller), out / "bundle", metadata=meta)
    archive = result.archive
    write_npz_atomically(out / "archive.npz", {"positions": archive.positions, "objectives": archive.objectives})
    write_json_atomic(out / "history.json", _history(result, budget_text(cfg, "+".join(names))))


#: How :func:`select_controller` picks, as recorded in ``training.json``.
SELECTION_RULE = (
    "candidates: the archive, then the personal bests (indices past the archive); "
    "rank by f1, then f2n + f3n; first of the top candidates that survives a full "
    "episode from every start pose and meets the interpretability targets on each, else the first "
    "that survives every start, else the largest mean survival x interpretability factor"
)


def _metadata(
    inputs: str,
    names: list[str],
    seed: int,
    cfg: FNNTrainConfig,
    objectives: np.ndarray,
    extra: dict[str, Any] | None,
    seeded: bool,
) -> dict[str, Any]:
    """The bundle's ``metadata``: inputs, worlds, seed, input mode, pressure, objectives, initialisation."""
    meta = {
        "inputs": inputs,
        "trained_in": "+".join(names),
        "trained_in_worlds": names,
        "seed": seed,
        "input_mode": cfg.input_mode,
        "interpretability_pressure": asdict(cfg.rollout.pressure),
        "objectives": list(OBJECTIVE_NAMES),
        "archive_objectives": objectives.tolist(),
        **(extra or {}),
    }
    # from scratch (None) unless a controller seeded the swarm; the caller may name it
    meta["initialised_from"] = (meta.get("initialised_from") or "a given controller") if seeded else None
    return meta


def _candidates(result: Any) -> tuple[np.ndarray, np.ndarray]:
    """The archive, then the particles' personal bests not in it (a pressured archive can be tiny)."""
    pool_x, pool_f = result.archive.positions, result.archive.objectives
    if result.pbest_positions is not None and result.pbest_objectives is not None:
        pool_x = np.concatenate([pool_x, result.pbest_positions])
        pool_f = np.concatenate([pool_f, result.pbest_objectives])
        _, first = np.unique(pool_x, axis=0, return_index=True)
        keep = np.sort(first)
        pool_x, pool_f = pool_x[keep], pool_f[keep]
    return pool_x, pool_f


def _history(result: Any, budget: str) -> dict[str, Any]:
    h = result.history
    return {
        "s_metric": h.s_metric.tolist(),
        "archive_size": h.archive_size.tolist(),
        "best_objectives": h.best_objectives.tolist(),
        "n_evaluations": h.n_evaluations.tolist(),
        "normalization": {"lower": [0, 0, 0], "upper": [1, 1, 1], "reference_point": 1.1},
        # what makes two s-metric curves comparable: same episodes, starts, normalisation and pressure
        "budget": budget,
    }


def _jsonable(value: Any) -> Any:
    return json.loads(json.dumps(value, default=lambda o: o.tolist() if hasattr(o, "tolist") else str(o)))
