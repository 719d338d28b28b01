"""The arena's numba kernels: compiled at their first call and cached next to the sources
(``envs/__pycache__``), so only the first run after an install, or after a change to the simulation,
waits for them (about a minute on 2 cores).

:func:`compile_kernels` plays a few steps of a small arena, which compiles every kernel a match uses
(or loads it from the cache, in about a second). The training program calls it in the learner
process before its collector starts, so the worker processes load the cache rather than each
compiling the same kernels at the same time. :func:`kernels_are_cached` says which of the two it
will be, so a program can say "compiling" only when it is.
"""

from __future__ import annotations

import importlib
from typing import Callable

import numpy as np

KERNEL_MODULES = ("envs.actions", "envs.navmesh", "envs.raycast", "envs.body", "envs.combat", "envs.dynamics",
                  "envs.perception", "envs.observation", "envs.masks", "envs.rewards", "envs.sim")
COMPILE_NOTE = "compiling the arena's kernels (about a minute, once per install)"


def _dispatchers(module_name: str) -> list:
    """The module's own jitted functions that numba caches under their own name (inlined ones are not)."""
    from numba.core.registry import CPUDispatcher

    module = importlib.import_module(module_name)
    return [f for f in vars(module).values() if isinstance(f, CPUDispatcher) and f.__module__ == module_name
            and f.targetoptions.get("inline") != "always"]


def kernels_are_cached() -> bool:
    """Whether numba's cache holds current kernels of every kernel module (so nothing compiles)."""
    for name in KERNEL_MODULES:
        try:  # numba's index of a function's cache: empty when missing or older than the source file
            if not any(f._cache._cache_file._load_index() for f in _dispatchers(name)):
                return False
        except (AttributeError, OSError):  # another numba's layout, or no cache at all: nothing to promise
            return True
    return True


def compile_kernels(on_compiled: Callable[[int], None] | None = None) -> None:
    """Compile (or load) every kernel a match uses by playing a short match on a small arena.

    ``on_compiled(n)`` is called after each function numba finishes compiling, with the count so far."""
    from numba.core import event

    from envs.actions import random_legal_actions
    from envs.parallel_env import parallel_env

    class Counter(event.Listener):
        count = 0

        def on_start(self, ev):
            pass

        def on_end(self, ev):
            Counter.count += 1
            if on_compiled is not None:
                on_compiled(Counter.count)

    counter = Counter()
    event.register("numba:compile", counter)
    try:
        env = parallel_env(map_size=(200.0, 160.0), max_steps=8)
        observations, _ = env.reset(seed=0)
        rng = np.random.default_rng(0)
        while env.agents:
            actions = random_legal_actions(rng, np.stack([observations[a]["head_masks"] for a in env.agents]))
            observations, *_ = env.step({a: actions[i] for i, a in enumerate(env.agents)})
        env.close()
    finally:
        event.unregister("numba:compile", counter)
