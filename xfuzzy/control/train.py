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

**Picking one controller, and training on until one passes**: :mod:`xfuzzy.control.selection`. The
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
)
from xfuzzy.control.selection import (
    SELECTION_RULE,
    Rounds,
)
from xfuzzy.fuzzy.names import SENTINEL_UNIVERSE
from xfuzzy.fuzzy.particles import ParticleBounds, SearchBox, box_around
from xfuzzy.fuzzy.tsk import TSK
from xfuzzy.optim.config import PSOConfig
from xfuzzy.optim.indicators import Normalization
from xfuzzy.optim.movbpso import MOVBPSO, write_npz_atomically
from xfuzzy.optim.state import GenerationInfo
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
    validation_starts: int = 0  # random start poses per training world used only by the verification
    max_generations: int | None = None  # train on past pso.n_generations until a candidate is verified, up to this
    extend_by: int = 4  # generations per extension (the verification runs after each)
    order: int = 0  # 1: first-order rules (searched only around a given one: search_box)
    search_box: SearchBox | None = None  # search within this box around ``initial`` instead of the bounds

    def __post_init__(self) -> None:
        if self.input_mode not in INPUT_MODES:
            raise ValueError(f"input_mode: expected one of {INPUT_MODES}, got {self.input_mode!r}")
        if self.validation_starts < 0:
            raise ValueError(f"validation_starts: expected 0 or more, got {self.validation_starts}")
        if self.max_generations is not None and self.max_generations < self.pso.n_generations:
            raise ValueError(
                f"max_generations: expected at least pso.n_generations ({self.pso.n_generations}), "
                f"got {self.max_generations}"
            )
        if self.extend_by < 1:
            raise ValueError(f"extend_by: expected at least 1 generation, got {self.extend_by}")
        if self.order not in (0, 1):
            raise ValueError(f"order: expected 0 (constant consequents) or 1 (first order), got {self.order!r}")
        if self.order == 1 and self.search_box is None:
            raise ValueError("order 1: first-order rules are searched around a given rule base (search_box)")

    @property
    def generation_cap(self) -> int:
        """The most generations a run may take (``pso.n_generations`` when it never extends)."""
        return self.pso.n_generations if self.max_generations is None else self.max_generations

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


# long: the signature and the docstring give each of its 11 parameters a line (39 lines); the body is 29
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
        worlds, source, cfg.rollout, shoulders=cfg.shoulders, input_range=cfg.input_range, order=cfg.order
    )
    opt = _optimiser(problem, cfg, seed, initial)
    t0 = time.perf_counter()
    rounds = Rounds(worlds, source, cfg)
    with _generation_bar(progress, cfg.pso.n_generations + 1, f"train-fnn ({source.name})") as callback:
        result = opt.run(callback=callback, checkpoint=out / "checkpoint.npz", resume=resume, more=rounds)
    train_seconds = time.perf_counter() - t0
    controller, chosen, chosen_f, checks = rounds.final(result)
    generations = rounds.record(cfg)
    meta = _metadata(source.name, names, seed, cfg, chosen_f, metadata, initial is not None)
    meta["generations"] = generations
    _write_run(out, controller, package, meta, result, cfg, names)
    summary = _summary(names, source, seed, cfg, meta, train_seconds, int(problem.evaluations), result)
    summary["chosen"] = {
        "archive_index": chosen,
        "candidate": "archive" if chosen < len(result.archive.positions) else "personal best",
        "objectives": chosen_f.tolist(),
    }
    summary.update(verification=checks, selection_rule=SELECTION_RULE, generations=generations)
    if cfg.search_box is not None and initial is not None:
        summary["search"] = search_record(initial, controller, cfg.search_box)
    write_json_atomic(out / "training.json", summary)
    return summary


def search_record(initial: TSK, chosen: TSK, box: SearchBox) -> dict[str, Any]:
    """What a search around ``initial`` kept: ``kept`` "given" (the search found nothing that ranked
    and verified better) or "searched", and how far it moved, as the largest share of the box's
    half-span any parameter moved (0: unchanged, 1: to the box's edge)."""
    lower, upper = box_around(initial.centres, initial.widths, initial.consequents, box)
    start, end = initial.to_particles(), chosen.to_particles()
    moved = np.abs(end - start) / np.maximum((upper - lower) / 2, 1e-12)
    return {
        "box": {k: getattr(box, k) for k in ("centres", "widths", "consequents", "slopes")},
        "kept": "given" if np.array_equal(start, end) else "searched",
        "moved_max": float(moved.max()),
        "moved_mean": float(moved.mean()),
    }


def _summary(
    names: list[str],
    source: InputSource,
    seed: int,
    cfg: FNNTrainConfig,
    meta: dict[str, Any],
    train_seconds: float,
    evaluations: int,
    result: Any,
) -> dict[str, Any]:
    """The start of ``training.json``: what was trained where, with which settings, for how long."""
    return {
        "world": "+".join(names),
        "worlds": names,
        "inputs": source.name,
        "seed": seed,
        "input_mode": cfg.input_mode,
        "input_range": None if cfg.input_range is None else list(cfg.input_range),
        "initialised_from": meta["initialised_from"],
        "config": _jsonable(asdict(cfg)),
        "train_seconds": round(train_seconds, 2),
        "episode_evaluations": evaluations,
        "final_s_metric": float(result.history.s_metric[-1]),
        "archive_size": len(result.archive.objectives),
    }


def _optimiser(problem: Any, cfg: FNNTrainConfig, seed: int, initial: TSK | None) -> MOVBPSO:
    """MO-VBPSO over the particle bounds (or ``cfg.search_box`` around ``initial``), ``initial`` (clipped
    into them) given to the first particle."""
    if cfg.search_box is not None:
        if initial is None or initial.order != cfg.order:
            raise ValueError(f"search_box: a search around a given rule base of order {cfg.order} needs one")
        lower, upper = box_around(initial.centres, initial.widths, initial.consequents, cfg.search_box)
    else:
        lower, upper = cfg.particle_bounds.arrays()
    init = None if initial is None else np.clip(initial.to_particles().reshape(1, -1), lower, upper)
    return MOVBPSO(problem, lower, upper, cfg.pso, seed=seed, normalization=UNIT_NORMALIZATION, initial_positions=init)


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
