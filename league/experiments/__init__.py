"""The paper's experiments (SPEC section 4): drivers that train several runs and measure them.

``python -m league.run +experiment=NAME`` hands a run to the driver of ``NAME``
when there is one (:func:`driver_for`); every other experiment is one training run.
"""

from __future__ import annotations

import importlib
from typing import Callable

# experiment name -> "module:function" of its driver, imported only when it runs (torch is slow to import)
DRIVERS = {"nsrl_vs_rl": "league.experiments.nsrl_vs_rl:run"}


def driver_for(experiment: str) -> Callable | None:
    """The driver ``driver(config, run_dir, stop)`` of an experiment, or None for a plain training run."""
    target = DRIVERS.get(experiment)
    if target is None:
        return None
    module, _, function = target.partition(":")
    return getattr(importlib.import_module(module), function)
