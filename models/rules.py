"""The rule table of the hierarchical action masks: which value chosen by an
earlier head forbids which values of a later head, in the same step.

The env's ``head_masks`` say what the *state* allows (no ammo: no fire; prone:
no jump; a navmesh path running: path_type held). These rules say what the
*values already chosen this step* allow; the policy ANDs both, head by head, in
the order of ``envs.spaces.HEAD_NAMES``. Rules are data: one table, compiled
into one boolean matrix over the flat mask layout; no head has an ``if`` of its
own. A rule may only look back (its trigger head comes before its target).

Where the env mask and the rules together leave a head no value, the rules
give way: the head falls back to the env mask alone (and, should the env mask
itself be empty, to every value), so a head always has a legal value.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from envs.spaces import HEAD_INDEX, HEAD_OFFSETS, HEADS, MASK_SIZE


@dataclass(frozen=True)
class ActionRule:
    when: str  # trigger head
    values: tuple[str, ...]  # values of the trigger head that fire the rule
    forbid: str  # a later head
    forbidden: tuple[str, ...]  # its values forbidden while the rule fires
    why: str


_DIRECTIONS = tuple(v for v in HEADS[HEAD_INDEX["motion"]].values if v != "none")

ACTION_RULES: tuple[ActionRule, ...] = (
    ActionRule("fire", ("fire",), "move_type", ("sprint",),
               "the core downgrades sprint to run while firing; choosing it is noise"),
    ActionRule("fire", ("fire",), "special", ("reload",),
               "a reload cannot start on a step that fires"),
    ActionRule("move_type", ("still",), "motion", _DIRECTIONS,
               "standing still has no direction"),
    ActionRule("path_type", ("navmesh_target", "navmesh_keep", "navmesh_cover"), "motion", _DIRECTIONS,
               "a navmesh path steers the agent: atomic motion is off"),
    ActionRule("move_type", ("sprint",), "posture", ("crouch", "prone"),
               "sprint needs standing (a jump from a sprint is allowed)"),
    ActionRule("move_type", ("sprint",), "special", ("ads",),
               "no aiming down sights while sprinting"),
    ActionRule("posture", ("prone", "jump"), "lean", ("left", "right"),
               "no leaning while prone or in the air"),
)


def _flat_index(head: str, value: str) -> int:
    h = HEAD_INDEX[head]
    try:
        return HEAD_OFFSETS[h] + HEADS[h].values.index(value)
    except ValueError:
        raise ValueError(f"action rule: head {head!r} has no value {value!r}; it has {HEADS[h].values}") from None


def forbid_matrix(rules: tuple[ActionRule, ...] = ACTION_RULES) -> np.ndarray:
    """``M[i, j]``: choosing flat value ``i`` forbids flat value ``j`` (both in ``head_masks`` layout)."""
    matrix = np.zeros((MASK_SIZE, MASK_SIZE), dtype=bool)
    for rule in rules:
        for head in (rule.when, rule.forbid):
            if head not in HEAD_INDEX:
                raise ValueError(f"action rule: unknown head {head!r}")
        if HEAD_INDEX[rule.when] >= HEAD_INDEX[rule.forbid]:
            raise ValueError(
                f"action rule {rule.when} -> {rule.forbid}: a rule can only forbid values of a later head"
            )
        if set(rule.forbidden) >= set(HEADS[HEAD_INDEX[rule.forbid]].values):
            raise ValueError(f"action rule {rule.when} -> {rule.forbid}: forbids every value of {rule.forbid!r}")
        for value in rule.values:
            i = _flat_index(rule.when, value)
            for target in rule.forbidden:
                matrix[i, _flat_index(rule.forbid, target)] = True
    return matrix


def rule_table_markdown(rules: tuple[ActionRule, ...] = ACTION_RULES) -> str:
    """The rule table as the markdown of ``docs/policy.md``."""
    def forbidden(rule: ActionRule) -> str:
        kept = [v for v in HEADS[HEAD_INDEX[rule.forbid]].values if v not in rule.forbidden]
        if len(kept) < len(rule.forbidden):
            return "all but " + ", ".join(kept)
        return ", ".join(rule.forbidden)

    rows = [f"| {r.when} = {', '.join(r.values)} | {r.forbid} | {forbidden(r)} | {r.why} |" for r in rules]
    return "| when | forbids in | values | why |\n| --- | --- | --- | --- |\n" + "\n".join(rows)
