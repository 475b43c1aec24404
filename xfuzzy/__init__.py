"""xfuzzy: an explainable hybrid CNN + fuzzy (TSK) controller that learns to follow walls.

Each subpackage names its public API in ``__all__`` and imports it on first use
(:func:`lazy_exports`), so that ``import xfuzzy.control`` costs nothing until a name is used:

- :mod:`xfuzzy.fuzzy`: the TSK rule base, its labels, export and interpretability;
- :mod:`xfuzzy.optim`: MO-VBPSO and its archive and indicators;
- :mod:`xfuzzy.vision`: the data set, the distance CNN, its training and inference;
- :mod:`xfuzzy.control`: rollouts, objectives, training the FNN, the hybrid, evaluation;
- :mod:`xfuzzy.explain`: the loader of a saved controller and explanations as data;
- :mod:`xfuzzy.pipeline`: the demo, its presets, the run folder's names and the seeds table;
- :mod:`xfuzzy.cli`: the ``xfuzzy`` command (the library never imports it).
"""

from __future__ import annotations

import importlib
import sys
from collections.abc import Callable, Mapping
from typing import Any

__version__ = "0.1.0"

__all__ = ["__version__", "lazy_exports"]


def lazy_exports(
    package: str, exports: Mapping[str, tuple[str, ...]]
) -> tuple[Callable[[str], Any], Callable[[], list[str]], list[str]]:
    """The ``__getattr__`` and ``__dir__`` (PEP 562) and the ``__all__`` of a package whose public names
    are imported from their modules on first use.

    A name must not be that of a module of the package (importing the module would replace it).

    Args:
        package: the package's ``__name__``.
        exports: each module of the package (its name inside the package) -> the public names it defines.

    Returns:
        (``__getattr__``, ``__dir__``, ``__all__``).

    >>> getattr_, dir_, names = lazy_exports("xfuzzy.optim", {"config": ("PSOConfig",)})
    >>> names, getattr_("PSOConfig").__name__
    (['PSOConfig'], 'PSOConfig')
    """
    homes = {name: module for module, names in exports.items() for name in names}

    def getattr_(name: str) -> Any:
        home = homes.get(name)
        if home is None:
            raise AttributeError(f"module {package!r} has no attribute {name!r}")
        value = getattr(importlib.import_module(f"{package}.{home}"), name)
        setattr(sys.modules[package], name, value)  # the next look-up is a plain attribute
        return value

    def dir_() -> list[str]:
        return sorted({*vars(sys.modules[package]), *homes})

    return getattr_, dir_, sorted(homes)
