"""What the project's command lines share: their names, "did you mean", the training program's short
usage and the commands that come after a run.

Every program is started as ``python -m MODULE`` and says so in its usage line (:func:`prog`). A
misspelt name gets the nearest known one (:func:`did_you_mean`). ``python -m league.run --help``
is :func:`train_usage`: the experiments, the config groups and their options, examples; the whole
config is ``--cfg job``. :func:`check_train_overrides` checks the command line's keys and group
options against the schema before hydra runs, so a misspelt key is named with its nearest
neighbour and no run directory is made for it. A run ends by printing where it went and what
to do next (:func:`next_commands`).
"""

from __future__ import annotations

import argparse
import difflib
from pathlib import Path
from typing import Iterable

CONF = Path(__file__).resolve().parents[1] / "conf"
# python -m league.run's groups (conf/<group>/), in the order of conf/config.yaml's defaults
TRAIN_GROUPS = ("env", "model", "algo", "collector", "league", "logger", "scale")
# One line each for --help; tests/test_cli.py keeps this in step with conf/experiment/.
EXPERIMENTS = {
    "smoke": "the default setup (mirror self-play, the paper's map) in about a minute: a check that all works",
    "quickstart": "the first real run: small arena, a curriculum from a still target up to bt_hard (~25 min)",
    "selfplay": "the league: self-play against snapshots and BT levels by PFSP, with Elo (RUN_DIR/league.db)",
    "bt_curriculum": "against bt_easy, then bt_medium, then bt_hard, moving up on evaluation win rate",
    "nsrl_vs_rl": "the paper's ablation: an NSRL arm and a pure-RL arm, then the win-rate, coverage and "
                  "bullet figures",
}


def prog(module: str) -> str:
    """The usage line's program name: how it is started (``python -m league.report``)."""
    return f"python -m {module}"


class ArgumentParser(argparse.ArgumentParser):
    """argparse's parser named ``python -m MODULE``, its module docstring as the description, and
    "did you mean" for a misspelt option."""

    def __init__(self, module: str, doc: str | None):
        super().__init__(prog=prog(module), description=doc, formatter_class=argparse.RawDescriptionHelpFormatter)

    def error(self, message: str):
        if message.startswith("unrecognized arguments: "):
            options = [o for action in self._actions for o in action.option_strings]
            message += "".join(did_you_mean(word.split("=")[0], options)
                               for word in message.split(": ", 1)[1].split() if word.startswith("-"))
        super().error(message)


def did_you_mean(word: str, choices: Iterable[str]) -> str:
    """`` (did you mean `clip_epsilon`?)`` for the nearest of ``choices``, or nothing when none is near."""
    close = difflib.get_close_matches(word, list(choices), n=1, cutoff=0.6)
    return f" (did you mean `{close[0]}`?)" if close else ""


def group_options(group: str) -> list[str]:
    return sorted(p.stem for p in (CONF / group).glob("*.yaml"))


def train_usage() -> str:
    """``python -m league.run --help``."""
    width = max(map(len, EXPERIMENTS))
    experiments = "\n".join(f"  {name:<{width}}  {line}" for name, line in EXPERIMENTS.items())
    groups = "\n".join(f"  {group:<9}  {', '.join(group_options(group))}" for group in TRAIN_GROUPS)
    return f"""usage: python -m league.run [+experiment=NAME] [GROUP=OPTION ...] [KEY=VALUE ...]

Trains a policy by PPO (docs/training.md); writes the run to outputs/<experiment>/<date>_<time>/.

experiments (+experiment=NAME, conf/experiment/):
{experiments}

groups (GROUP=OPTION, conf/GROUP/):
{groups}

keys: any key of the config, e.g. collector.total_frames=100000, algo.lr=1e-3, seed=1, device=cuda;
  resume=RUN_DIR continues a run (collector.total_frames=N raises its budget),
  init_from=RUN_DIR|CHECKPOINT|SNAPSHOT starts a new run from trained weights.

examples:
  python -m league.run +experiment=smoke
  python -m league.run +experiment=quickstart
  python -m league.run +experiment=selfplay env=small collector.workers=1 time_limit_minutes=30

the whole config, with every key and its value: python -m league.run [overrides] --cfg job
hydra's own options: python -m league.run --hydra-help
"""


def _schema_error(path: list[str], node, override: str) -> str | None:
    """Why ``path`` names no key of the structured config ``node``, or None if it does."""
    from omegaconf import DictConfig, ListConfig, OmegaConf

    walked = []
    for part in path:
        if isinstance(node, ListConfig):
            return None  # an element of a list: its entries are checked after hydra
        if not isinstance(node, DictConfig) or OmegaConf.get_type(node) is dict:
            return None  # a dict of free keys (algo.entropy_head_coeffs) or a plain value
        where = ".".join(walked) or "the config"
        if part not in node:
            return f"{override}: {where} has no key `{part}`{did_you_mean(part, node.keys())}"
        node = node._get_node(part)
        walked.append(part)
    return None


def check_train_overrides(arguments: list[str]) -> str | None:
    """The first problem with the training program's command line, or None.

    Checks every ``key=value`` against the schema (``TrainConfig``) and every ``group=option`` against
    ``conf/``; hydra's own keys and flags are left to hydra."""
    from hydra.core.override_parser.overrides_parser import OverridesParser
    from hydra.errors import HydraException
    from omegaconf import OmegaConf

    # overrides are KEY=VALUE or ~KEY; a word without "=" is the value of one of hydra's flags (--cfg job)
    overrides = [a for a in arguments if not a.startswith("-") and ("=" in a or a.startswith("~"))]
    try:
        parsed = OverridesParser.create().parse_overrides(overrides)
    except HydraException as err:
        return " ".join(str(err).split())
    schema = None
    for override in parsed:
        key = override.key_or_group
        if key.startswith(("hydra.", "hydra/")) or key == "hydra":
            continue
        if key in (*TRAIN_GROUPS, "experiment") and not override.is_delete():
            options = group_options(key)
            value = override.value()
            if isinstance(value, str) and value not in options:
                return (f"{override.input_line}: {key} has no option `{value}`{did_you_mean(value, options)}; "
                        f"the options are {', '.join(options)} (conf/{key}/)")
            continue
        if schema is None:
            from league.train.config import TrainConfig, register_schema

            register_schema()
            schema = OmegaConf.structured(TrainConfig)
        problem = _schema_error(key.split("."), schema, override.input_line)
        if problem is not None:
            return problem
    return None


def shown_path(path: Path) -> str:
    """``path`` as a person would type it here: relative to the working directory when inside it."""
    path = Path(path).resolve()
    try:
        return str(path.relative_to(Path.cwd()))
    except ValueError:
        return str(path)


def next_commands(run_dir: Path, extension: str | None, again: Iterable[str] = ()) -> list[str]:
    """The closing lines of a training run: where it went and the commands to go on from it.

    ``extension``: the override that trains a finished run on (``collector.total_frames=5120``); ``""``
    for none; None for a run that was stopped, which resumes as it is. ``again``: the overrides that make
    a run like this one (its experiment, groups and sizes), for a new run from its weights. An experiment
    of several runs (``nsrl_vs_rl``'s arms) gets the evaluation commands of each."""
    run = shown_path(run_dir)
    lines = [f"run directory: {run}"]
    lines.append("next:")
    lines.append(f"  tensorboard --logdir {run}   # the run's curves")
    arms = [p.parent for p in sorted(Path(run_dir).glob("*/config.yaml"))]  # an experiment of several runs
    for trained in [Path(run_dir), *arms]:
        if not (trained / "checkpoints").is_dir():
            continue
        t = shown_path(trained)
        lines.append(f"  python -m league.evaluate policy:{t} --opponent bt_easy   # its newest weights, 100 matches")
        lines.append(f"  python -m league.evaluate {t} --matches 16 --plot {t}/curve.png   # every checkpoint")
        lines.append(f"  python -m league.watch policy:{t} --opponent bt_easy --out {t}/match.mp4   # see it fight")
    if (Path(run_dir) / "league.db").is_file():
        lines.append(f"  python -m league.report {run}   # the league's Elo leaderboard")
    if (Path(run_dir) / "checkpoints").is_dir():
        lines.append(f"  python -m league.export {run} --out policy.onnx   # the policy for a game engine")
    if extension is None:
        lines.append(f"  python -m league.run resume={run}   # continue where it stopped")
    elif extension:
        lines.append(f"  python -m league.run resume={run} {extension}   # train on, twice the budget")
    if (Path(run_dir) / "checkpoints").is_dir():
        like = "".join(f"{o} " for o in again)
        lines.append(f"  python -m league.run {like}init_from={run}   # a new run from these weights")
    return lines


def live_console():
    """The console of live displays (progress bars), or None where stdout is no terminal.

    On a terminal the root logger's stream handlers (hydra's) are swapped for rich's handler on the
    same console, so log lines print above a live bar instead of being glued onto it."""
    import logging

    from rich import get_console
    from rich.logging import RichHandler

    console = get_console()
    if not console.is_terminal:
        return None
    root = logging.getLogger()
    for handler in list(root.handlers):
        if type(handler) is logging.StreamHandler:
            root.removeHandler(handler)
            rich_handler = RichHandler(console=console, show_path=False, log_time_format="[%X]")
            rich_handler.setLevel(handler.level)
            root.addHandler(rich_handler)
    return console
