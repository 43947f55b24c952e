"""AlignOptions: grouped per phase, every field still reachable by the flat name it always had."""

from __future__ import annotations

import numpy as np
import pytest

from svgshade.align import AlignOptions, ComponentOptions, KeepOptions, RegisterOptions, align
from svgshade.errors import InputError
from svgshade.scene import Canvas, Scene

# The flat option list as it was before the grouping, with its defaults: command lines and option
# dicts written against it must keep working and mean the same.
FLAT_DEFAULTS = dict(
    size=224, backend="auto", temperature=0.02, threshold=0.0625, registration="similarity",
    colors="exemplar", trace_tolerance=0.5, min_visible=4, share_components=True, in_place=True,
    min_fit=0.6, refine=2, refine_rescue=0.85, keep_hidden=True, in_place_cover=0.5,
    in_place_delta_e=18.0, calibrate=True, keep_agree=0.6, keep_agree_unmatched=0.85,
    agree_delta_e=30.0, agree_reach=1, accept_agree=0.8, occluded_floor=0.6, max_spill=0.5,
    soft_spill=0.2, soft_spill_agree=0.95, container_share=0.5, spill_fit=0.85, recolor_iou=0.8,
    recolor_cover=0.85, min_edges=0.2, min_edge_samples=20, follow_container=True, follow_agree=0.95,
    follow_min_visible=50, group_tolerance=0.04, claim_cover=0.5,
)


def test_every_old_flat_name_is_there_with_its_default() -> None:
    opt = AlignOptions()
    for name, value in FLAT_DEFAULTS.items():
        got = opt.flat(name)
        assert got == value and type(got) is type(value), name


def test_with_flat_sets_the_field_in_its_group_and_leaves_the_original() -> None:
    base = AlignOptions()
    opt = base.with_flat(min_fit=0.3, in_place_cover=0.7, size=128, bg_tolerance=5.0)
    assert opt.register.min_fit == 0.3 and opt.keep.in_place_cover == 0.7 and opt.size == 128
    assert opt.components.bg_tolerance == 5.0
    assert base.register.min_fit == 0.6 and base.components.bg_tolerance == 12.0  # a copy
    grouped = AlignOptions(keep=KeepOptions(in_place_cover=0.7), register=RegisterOptions(min_fit=0.3),
                           size=128, components=ComponentOptions(bg_tolerance=5.0))
    assert grouped == opt
    assert AlignOptions.from_flat(min_fit=0.3) == AlignOptions(register=RegisterOptions(min_fit=0.3))


def test_to_flat_round_trips() -> None:
    opt = AlignOptions.from_flat(min_fit=0.3, colors="image", smooth=False)
    flat = opt.to_flat()
    assert flat["min_fit"] == 0.3 and flat["colors"] == "image" and flat["smooth"] is False
    assert "keep" not in flat and "components" not in flat
    assert AlignOptions.from_flat(**flat) == opt


def test_flat_names_are_unique_and_cover_every_group_field() -> None:
    names = AlignOptions.flat_names()
    assert set(FLAT_DEFAULTS) <= set(names)
    assert names["min_fit"] == "register" and names["colors"] == "accept" and names["size"] is None


def test_unknown_names_are_input_errors() -> None:
    with pytest.raises(InputError, match="unknown alignment option 'min_fti'"):
        AlignOptions().with_flat(min_fti=0.5)
    with pytest.raises(InputError, match="unknown alignment option"):
        AlignOptions().flat("nope")
    with pytest.raises(InputError, match="unknown alignment option 'nope'"):
        align(Scene(canvas=Canvas(width=8, height=8, view_box=(0, 0, 8, 8)), paths=[]),
              np.ones((8, 8, 3), np.float32), nope=1)


@pytest.mark.parametrize("flat", [dict(registration="rigid"), dict(colors="both"), dict(size=8),
                                  dict(temperature=0.0)])
def test_bad_values_are_input_errors(flat: dict) -> None:
    with pytest.raises(InputError):
        AlignOptions.from_flat(**flat).validate()
