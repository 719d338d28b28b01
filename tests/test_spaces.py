"""The spaces module is the paper's table 1, exactly."""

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
