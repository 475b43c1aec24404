"""What evolves during a MO-VBPSO run and what it hands back: the swarm state, the per-generation
history, the callback's view and the result; and the checkpoint that stores the state.

Checkpoints are one ``.npz`` file (arrays plus a JSON header, never pickle) written atomically
(:func:`xfuzzy.fsio.write_npz_atomic`), so a run resumed from generation k ends exactly where an
uninterrupted one does.
"""

from __future__ import annotations

import json
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from xfuzzy.fsio import write_npz_atomic
from xfuzzy.optim.archive import Archive

FloatArray = NDArray[np.float64]

CHECKPOINT_FORMAT = "xfuzzy.optim.movbpso/checkpoint"
CHECKPOINT_VERSION = 1


@dataclass
class History:
    """Per-generation record, one row per generation 0..t (generation 0 is the initial swarm).

    Attributes:
        s_metric: hypervolume of the archive under the run's normalisation (NaN without one), (G,).
        archive_size: archive members, (G,).
        best_objectives: best value of each objective found so far, (G, M).
        best_fitness: best scalar fitness found so far, (G,).
        n_evaluations: objective evaluations so far, (G,).
    """

    s_metric: FloatArray
    archive_size: NDArray[np.int64]
    best_objectives: FloatArray
    best_fitness: FloatArray
    n_evaluations: NDArray[np.int64]

    @classmethod
    def empty(cls, n_objectives: int) -> History:
        """A history with no generation yet."""
        return cls(
            s_metric=np.empty(0),
            archive_size=np.empty(0, dtype=np.int64),
            best_objectives=np.empty((0, n_objectives)),
            best_fitness=np.empty(0),
            n_evaluations=np.empty(0, dtype=np.int64),
        )

    def __len__(self) -> int:
        return int(self.s_metric.shape[0])

    def append(
        self,
        s_metric: float,
        archive_size: int,
        best_objectives: FloatArray,
        best_fitness: float,
        n_evaluations: int,
    ) -> None:
        """Add the row of one generation."""
        self.s_metric = np.append(self.s_metric, s_metric)
        self.archive_size = np.append(self.archive_size, np.int64(archive_size))
        self.best_objectives = np.vstack([self.best_objectives, best_objectives[None, :]])
        self.best_fitness = np.append(self.best_fitness, best_fitness)
        self.n_evaluations = np.append(self.n_evaluations, np.int64(n_evaluations))

    def copy(self) -> History:
        """An independent copy."""
        return History(**{name: value.copy() for name, value in asdict(self).items()})


@dataclass
class SwarmState:
    """Everything that evolves during a run (the generator's state aside)."""

    generation: int
    positions: FloatArray  # (P, D)
    velocities: FloatArray  # (P, D)
    objectives: FloatArray  # (P, M)
    pbest_positions: FloatArray  # (P, D)
    pbest_objectives: FloatArray  # (P, M)
    pbest_fitness: FloatArray  # (P,)
    archive: Archive
    history: History
    n_evaluations: int = 0


@dataclass(frozen=True)
class GenerationInfo:
    """What a callback sees after each generation (copies: changing them changes nothing)."""

    generation: int
    positions: FloatArray  # (P, D)
    velocities: FloatArray  # (P, D)
    objectives: FloatArray  # (P, M)
    archive: Archive
    history: History


@dataclass(frozen=True)
class PSOResult:
    """Outcome of a run.

    Attributes:
        archive: the final non-dominated set (positions (K, D), maximised objectives (K, M)).
        history: per-generation record (generations 0..T).
        best_position: mode "single": the global best; mode "multi": the archive member with the
            largest scalar fitness. Shape (D,).
        best_fitness: its scalar fitness.
        positions: the final swarm (P, D).
        pbest_positions: (P, D) each particle's personal best position (None when not given).
        pbest_objectives: (P, M) the objectives of those personal bests (None when not given).
    """

    archive: Archive
    history: History
    best_position: FloatArray
    best_fitness: float
    positions: FloatArray = field(repr=False)
    pbest_positions: FloatArray | None = field(default=None, repr=False)
    pbest_objectives: FloatArray | None = field(default=None, repr=False)


def save_checkpoint(path: Path, identity: dict[str, Any], state: SwarmState, rng: np.random.Generator) -> None:
    """Write the run's state after a generation as one ``.npz`` (arrays + a JSON header), atomically."""
    header = {
        "format": CHECKPOINT_FORMAT,
        "version": CHECKPOINT_VERSION,
        **identity,
        "generation": state.generation,
        "n_evaluations": state.n_evaluations,
        "n_objectives": state.archive.n_objectives,
        "bit_generator_state": rng.bit_generator.state,
    }
    arrays = {
        "header": np.array(json.dumps(header)),
        "positions": state.positions,
        "velocities": state.velocities,
        "objectives": state.objectives,
        "pbest_positions": state.pbest_positions,
        "pbest_objectives": state.pbest_objectives,
        "pbest_fitness": state.pbest_fitness,
        "archive_positions": state.archive.positions,
        "archive_objectives": state.archive.objectives,
        **{f"history_{name}": value for name, value in asdict(state.history).items()},
    }
    write_npz_atomic(path, arrays)


def load_checkpoint(
    path: Path, identity: dict[str, Any], archive_capacity: int, rng: np.random.Generator
) -> SwarmState:
    """Read a checkpoint written with the same ``identity`` (else ValueError) and restore ``rng``'s state."""
    if not path.is_file():
        raise FileNotFoundError(f"MOVBPSO: no checkpoint to resume at {path}")
    with np.load(path, allow_pickle=False) as data:
        arrays = {name: data[name] for name in data.files}
    header = json.loads(str(arrays.pop("header")))
    if header.get("format") != CHECKPOINT_FORMAT or header.get("version") != CHECKPOINT_VERSION:
        raise ValueError(f"{path}: not a MO-VBPSO checkpoint of version {CHECKPOINT_VERSION}")
    for key, expected in identity.items():
        if header.get(key) != expected:
            raise ValueError(
                f"{path}: checkpoint field {key!r} is {header.get(key)!r}, "
                f"this optimiser has {expected!r}; "
                "resume only with the same config, seed, bounds, normalisation and initial positions"
            )
    rng.bit_generator.state = header["bit_generator_state"]
    archive = Archive(archive_capacity, int(identity["n_dimensions"]), int(header["n_objectives"]))
    archive.positions, archive.objectives = arrays["archive_positions"], arrays["archive_objectives"]
    history = History(**{name: arrays[f"history_{name}"] for name in History.__dataclass_fields__})
    return SwarmState(
        generation=int(header["generation"]),
        positions=arrays["positions"],
        velocities=arrays["velocities"],
        objectives=arrays["objectives"],
        pbest_positions=arrays["pbest_positions"],
        pbest_objectives=arrays["pbest_objectives"],
        pbest_fitness=arrays["pbest_fitness"],
        archive=archive,
        history=history,
        n_evaluations=int(header["n_evaluations"]),
    )
