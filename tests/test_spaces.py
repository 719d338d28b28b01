"""The spaces module is the paper's table 1, exactly."""

import re
from pathlib import Path

import numpy as np
import pytest

from envs import spaces as sp


def test_action_heads_have_the_papers_sizes_in_order():
    assert sp.HEAD_NAMES == ("fire", "gun_yaw", "gun_pitch", "move_type", "path_type", "motion", "posture",
                             "lean", "special")
    assert sp.HEAD_SIZES == (2, 13, 8, 4, 4, 17, 4, 3, 3)
    assert list(sp.action_space().nvec) == list(sp.HEAD_SIZES)


def test_observation_parts_have_the_papers_shapes():
    space = sp.observation_space()
    assert space["basic"].shape == (124,)
    assert space["opponent"].shape == (99,)
    assert space["env"].shape == (301,)
    assert space["depth"].shape == (40, 80)
    assert space["lidar"].shape == (144, 3)
    assert space["head_masks"].shape == (sum(sp.HEAD_SIZES),)


def test_every_head_value_is_named_and_yaw_includes_zero():
    for head in sp.HEADS:
        assert len(set(head.values)) == head.size and head.meaning
    assert 0.0 in sp.GUN_YAW_DELTAS_DEG and 0.0 in sp.GUN_PITCH_DELTAS_DEG
    assert len(sp.MOTION_ANGLES_DEG) == 16 and sp.HEADS[sp.H_MOTION].values[sp.MOTION_NONE] == "none"


def test_slot_tables_cover_each_vector_exactly_once():
    for table in (sp.BASIC, sp.OPPONENT, sp.ENV):
        covered = np.zeros(table.size, int)
        for name in table.names():
            covered[table.slice(name)] += 1
        assert (covered == 1).all(), table.part


def test_a_slot_table_that_does_not_add_up_is_rejected():
    with pytest.raises(ValueError, match="add up to 3"):
        sp.SlotTable("basic", 124, [sp.Slot("a", 3, "x")])


def test_spaces_are_fresh_objects_so_seeding_one_env_leaves_others_alone():
    assert sp.action_space() is not sp.action_space()


def test_split_masks_names_each_heads_slice():
    masks = np.arange(sp.MASK_SIZE) % 2
    parts = sp.split_masks(masks)
    assert list(parts) == list(sp.HEAD_NAMES)
    assert [len(v) for v in parts.values()] == list(sp.HEAD_SIZES)


def test_docs_spaces_md_is_generated_from_this_module():
    from pathlib import Path
    doc = Path(__file__).resolve().parents[1] / "docs" / "spaces.md"
    assert doc.read_text() == sp.markdown() + "\n", "run: python -m envs.spaces > docs/spaces.md"


def test_every_scale_is_a_number_or_an_arena_scale():
    arena = sp.arena_scales()
    for table in (sp.BASIC, sp.OPPONENT, sp.ENV):
        for slot in table.slots:
            assert len(slot.scales()) == slot.size, (table.part, slot.name)
            for scale in slot.scales():
                if isinstance(scale, str):
                    assert getattr(arena, scale) > 0, (table.part, slot.name, scale)
                else:
                    assert scale is None or scale > 0, (table.part, slot.name, scale)
            # a meaning that divides by a number names the number the slot carries
            for number in re.findall(r"/ (\d+(?:\.\d+)?)", slot.meaning):
                assert float(number) in slot.scales(), (table.part, slot.name, number)


def test_scales_are_written_in_spaces_py_only():
    """The encoder and the behaviour trees' decoder divide and multiply by envs.spaces' names, never by a
    number of their own (halves and doubles of the map's [-1, 1] scaling aside)."""
    root = Path(__file__).resolve().parents[1]
    literal = re.compile(r"/\s*(\d+\.\d*)|(?<![\w.])(\d+\.\d*)\s*\*(?!\*)")
    for name in ("envs/observation.py", "envs/perception.py", "league/bt/percept.py"):
        for number, line in ((a or b, line) for line in (root / name).read_text().splitlines()
                             for a, b in literal.findall(line)):
            assert float(number) in (0.5, 2.0), f"{name}: {line.strip()!r} scales by {number}, expected a name " \
                                                "of envs/spaces.py"


def test_arena_scales_follow_the_arena_config():
    from envs.config import ArenaConfig

    config = ArenaConfig(lidar_range=25.0)
    config.combatant.pitch_limit_deg = 45.0
    scales = sp.arena_scales(config)
    assert (scales.lidar_range_m, scales.pitch_limit_deg) == (25.0, 45.0)
    assert sp.arena_scales() == sp.arena_scales(ArenaConfig())
