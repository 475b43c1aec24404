"""The names a rule base's variables take, in one place: the inputs S1..Sn (the lidar's left sectors,
S1 the side-most), the output ``steer`` and the universe of an unclamped controller."""

from __future__ import annotations

from sim2d.config import SENTINEL

#: Input names when none are given: lidar sectors S1..Sn (S1 the side-most).
INPUT_PREFIX = "S"
#: Name of the single output: the steering (yaw-rate) command, positive turns left.
DEFAULT_OUTPUT_NAME = "steer"
#: The universe of an unclamped controller (the paper's form): 0 m up to the out-of-range sentinel.
SENTINEL_UNIVERSE: tuple[float, float] = (0.0, SENTINEL)


def default_input_names(n_inputs: int) -> tuple[str, ...]:
    """Return the default input names S1..Sn.

    >>> default_input_names(4)
    ('S1', 'S2', 'S3', 'S4')
    """
    return tuple(f"{INPUT_PREFIX}{j + 1}" for j in range(n_inputs))


#: The four left lidar sectors the controllers read, S1 (side-most) to S4.
LEFT_SECTORS: tuple[str, ...] = default_input_names(4)
