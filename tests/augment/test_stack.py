"""parse_stack / AugmentStack: parts, order, canonical text, round trip, errors."""

import pytest
import torch

from augment import (
    OPERATOR_SYNTAX,
    AugmentError,
    AugmentSpecError,
    AugmentStack,
    Compose,
    Crop,
    Cutout,
    DynamicObstacles,
    Linear,
    parse_stack,
)


def test_the_papers_dyn_crop_cutout_splits_into_image_and_dynamic_parts():
    stack = parse_stack("dyn:6+crop+cutout")
    assert stack.image == Compose([Crop(), Cutout()])
    assert stack.dynamic == DynamicObstacles(count=6)
    assert str(stack) == "dyn:6+crop+cutout"


def test_image_operators_keep_the_order_written():
    assert parse_stack("cutout+crop").image == Compose([Cutout(), Crop()])
    assert parse_stack("crop+cutout").image == Compose([Crop(), Cutout()])
    assert parse_stack("cutout+crop") != parse_stack("crop+cutout")


def test_arguments_reach_the_operators():
    stack = parse_stack("crop:0.1+cutout:0.05-0.2+dyn:3")
    assert stack.image == Compose([Crop(0.1), Cutout(scale=(0.05, 0.2))])
    assert stack.dynamic == DynamicObstacles(count=3)


def test_none_means_no_image_operator_and_no_pedestrians():
    stack = parse_stack("none")
    assert stack.image == Compose([]) and stack.dynamic is None
    assert str(stack) == "none" and str(AugmentStack()) == "none"


def test_a_curriculum_ramps_over_the_first_half_of_total_steps():
    stack = parse_stack("dyn:0-12", total_steps=1001)
    assert stack.dynamic == DynamicObstacles(schedule=Linear(0, 12, 0, 500))
    assert stack.image == Compose([])


@pytest.mark.parametrize(
    "spec, canonical",
    [
        ("dyn:6+crop+cutout", "dyn:6+crop+cutout"),
        ("crop+cutout+dyn:6", "dyn:6+crop+cutout"),  # the dynamic part comes first
        (" crop + dyn:3 ", "dyn:3+crop"),  # whitespace around parts ignored
        ("crop:0.08", "crop"),  # defaults left out
        ("crop:0.080", "crop"),
        ("cutout:0.02-0.33", "cutout"),
        ("cutout:.05-0.2", "cutout:0.05-0.2"),
        ("cutout:1e-3-5e-1", "cutout:0.001-0.5"),
        ("cutout:0.00001-0.2+crop:0.3", "cutout:1e-05-0.2+crop:0.3"),
        ("dyn:0", "dyn:0"),
        ("dyn:0-12+cutout", "dyn:0-12+cutout"),
        ("dyn:12-3", "dyn:12-3"),
        ("none", "none"),
    ],
)
def test_str_gives_the_canonical_spec_and_it_parses_back_to_an_equal_stack(spec, canonical):
    stack = parse_stack(spec, total_steps=1000)
    assert str(stack) == canonical
    assert parse_stack(str(stack), total_steps=1000) == stack
    assert str(parse_stack(canonical, total_steps=1000)) == canonical


@pytest.mark.parametrize(
    "spec, part, problem",
    [
        ("crop:2", "crop:2", "bad fraction"),
        ("crop:0", "crop:0", "bad fraction"),
        ("crop:", "crop:", "needs a fraction"),
        ("crop:abc", "crop:abc", "needs a fraction"),
        ("dyn:-1", "dyn:-1", "needs a pedestrian count"),
        ("dyn:1.5", "dyn:1.5", "needs a pedestrian count"),
        ("dyn", "dyn", "needs a pedestrian count"),
        ("blur", "blur", "is not an operator"),
        ("Crop", "Crop", "is not an operator"),
        ("crop+crop", "crop", "at most once"),
        ("crop+crop:0.1", "crop:0.1", "at most once"),
        ("dyn:3+dyn:6", "dyn:6", "at most once"),
        ("", "", "is empty"),
        ("   ", "   ", "is empty"),
        ("crop++cutout", "", "empty part"),
        ("crop+", "", "empty part"),
        ("none+crop", "none", "must stand alone"),
        ("crop+none", "none", "must stand alone"),
        ("none:1", "none:1", "takes no argument"),
        ("cutout:0.5", "cutout:0.5", "needs an area range"),
        ("cutout:0.3-0.1", "cutout:0.3-0.1", "bad area range"),
        ("cutout:0-0.2", "cutout:0-0.2", "bad area range"),
        ("cutout:0.1-2", "cutout:0.1-2", "bad area range"),
        ("dyn:0-12", "dyn:0-12", "needs the training length"),
    ],
)
def test_a_bad_spec_quotes_the_bad_part_and_lists_the_valid_operators(spec, part, problem):
    with pytest.raises(AugmentSpecError) as caught:
        parse_stack(spec)
    message = str(caught.value)
    assert isinstance(caught.value, ValueError)
    assert f"bad augment spec {spec!r}: {part!r}" in message
    assert problem in message
    for syntax in OPERATOR_SYNTAX:
        assert syntax in message
    assert caught.value.part == part and caught.value.spec == spec


def test_a_spec_that_is_not_a_string_is_rejected():
    with pytest.raises(AugmentSpecError, match="expected a string"):
        parse_stack(["crop"])


def test_a_bad_total_steps_is_rejected():
    with pytest.raises(AugmentError, match=r"total_steps: expected an integer >= 1 or None, got 0"):
        parse_stack("dyn:0-12", total_steps=0)


@pytest.mark.parametrize(
    "image, dynamic, problem",
    [
        (Compose([Crop(), Crop(0.1)]), None, "appears twice"),
        (Compose([Cutout(ratio=(0.5, 2.0))]), None, "ratio or fill value"),
        (Compose([Cutout(value=1.0)]), None, "ratio or fill value"),
        (Compose([Compose([Crop()])]), None, "cannot be written"),
        (Compose([]), DynamicObstacles(schedule=Linear(0, 12, 10, 50)), "ramps from step 0"),
    ],
)
def test_a_stack_a_spec_cannot_write_is_refused(image, dynamic, problem):
    with pytest.raises(AugmentSpecError, match=problem):
        AugmentStack(image=image, dynamic=dynamic)


def test_wrong_part_types_are_refused():
    with pytest.raises(AugmentError, match="AugmentStack image: expected a Compose, got Crop"):
        AugmentStack(image=Crop())
    with pytest.raises(AugmentError, match="AugmentStack dynamic: expected DynamicObstacles or None, got int"):
        AugmentStack(dynamic=6)


def test_train_and_eval_reach_every_image_operator_and_output_shape_follows_the_image_part():
    stack = parse_stack("dyn:6+crop+cutout")
    assert stack.eval() is stack and not stack.training
    assert all(not operator.training for operator in stack.image.operators)
    frames = torch.rand(4, 1, 64, 64)
    assert torch.equal(stack.image(frames), frames[:, :, 2:61, 2:61])  # center crop, no cutout
    assert stack.train() is stack and stack.training
    assert all(operator.training for operator in stack.image.operators)
    assert stack.output_shape((4, 1, 64, 64)) == (4, 1, 59, 59)
    assert stack.output_shape((1, 128, 128)) == (1, 118, 118)
    assert parse_stack("dyn:6").output_shape((1, 128, 128)) == (1, 128, 128)


def test_cutout_with_a_colon_and_nothing_after_it_needs_an_area_range():
    """``cutout:`` is not ``cutout``: the empty argument is an error, not the default range."""
    with pytest.raises(AugmentSpecError, match="needs an area range"):
        parse_stack("cutout:")


def test_the_refusals_of_unwritable_operators_name_the_operator_and_the_reason():
    with pytest.raises(AugmentSpecError) as caught:
        AugmentStack(image=Compose([Cutout(value=1.0)]))
    assert caught.value.part == "cutout"
    assert "'cutout' has a ratio or fill value a spec cannot express (only the area range)\n" in str(caught.value)
    with pytest.raises(AugmentSpecError) as caught:
        AugmentStack(image=Compose([Compose([Crop()])]))
    assert caught.value.part == "Compose"
    assert "'Compose' cannot be written as a spec operator\n" in str(caught.value)


@pytest.mark.parametrize("spec, name", [("crop+crop", "crop"), ("cutout+crop+cutout:0.1-0.2", "cutout")])
def test_a_repeated_operator_is_named_as_the_repeat(spec, name):
    """The problem text itself, not the list of valid operators (which also says "at most once")."""
    with pytest.raises(AugmentSpecError) as caught:
        parse_stack(spec)
    assert f" repeats {name!r}; each operator may appear at most once\n" in str(caught.value)
