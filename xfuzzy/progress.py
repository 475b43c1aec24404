"""The one meaning of ``progress=`` in every long call (:func:`xfuzzy.vision.dataset.collect_dataset`,
:func:`xfuzzy.vision.train.train_cnn`, :func:`xfuzzy.control.train.train_fnn`, :func:`xfuzzy.pipeline.run_demo`).

- ``False`` or ``None``: silent;
- ``True``: a progress bar on the terminal (tqdm, on stderr);
- a callable: called with each step's report (the frames recorded so far, an epoch's record, a
  generation's :class:`xfuzzy.optim.state.GenerationInfo`), and no bar.

>>> seen = []
>>> notify(seen.append, 3), notify(True, 4), seen
(None, None, [3])
>>> shows_bar(True), shows_bar(seen.append), shows_bar(None)
(True, False, False)
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any, TypeAlias, TypeVar

T = TypeVar("T")

#: Called with each step's report.
ProgressCallback: TypeAlias = Callable[[T], object]
#: What a long call's ``progress=`` takes (module docstring).
Progress: TypeAlias = bool | ProgressCallback[T] | None


def shows_bar(progress: Progress[Any]) -> bool:
    """Whether ``progress`` asks for a progress bar."""
    return progress is True


def notify(progress: Progress[T], report: T) -> None:
    """Give ``report`` to ``progress`` if it is a callable."""
    if callable(progress):
        progress(report)
