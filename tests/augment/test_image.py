"""Crop and Cutout: geometry, statistics (fixed seeds, thousands of frames), modes, errors."""

import math

import numpy as np
import pytest
import torch

from augment import AugmentError, Compose, Crop, Cutout


def generator(seed: int, device: str = "cpu") -> torch.Generator:
    return torch.Generator(device=device).manual_seed(seed)


def coordinate_frames(batch: int, channels: int, height: int, width: int) -> torch.Tensor:
    """Frames whose pixel value is its flat index row * width + col (plus 0.25 * channel)."""
    index = torch.arange(height * width, dtype=torch.float64).reshape(1, 1, height, width)
    offset = 0.25 * torch.arange(channels, dtype=torch.float64).reshape(1, channels, 1, 1)
    return (index + offset).expand(batch, channels, height, width).contiguous()


def crop_offsets(crop: Crop, batch: int, chunks: int, height: int, width: int, seed: int):
    """Top/left offsets of `chunks * batch` training crops, read back from the output pixels."""
    g = generator(seed)
    frames = coordinate_frames(batch, 1, height, width)
    flat = torch.cat([crop(frames, generator=g)[:, 0, 0, 0] for _ in range(chunks)]).long()
    return (flat // width).numpy(), (flat % width).numpy()


def cutout_boxes(cutout: Cutout, batch: int, chunks: int, height: int, width: int, seed: int):
    """(top, left, h, w) of the erased rectangle of each frame, measured on the output of all-ones frames."""
    g = generator(seed)
    frames = torch.ones(batch, 1, height, width)
    boxes = []
    for _ in range(chunks):
        erased = cutout(frames, generator=g)[:, 0] == cutout.value
        rows, cols = erased.any(dim=2), erased.any(dim=1)
        h, w = rows.sum(1), cols.sum(1)
        # the erased set must be exactly the rectangle its bounding box spans
        assert torch.equal(erased.sum((1, 2)), h * w)
        boxes.append(torch.stack([rows.float().argmax(1), cols.float().argmax(1), h, w], 1))
    return torch.cat(boxes).numpy()


def chi_square_uniform(counts: np.ndarray) -> float:
    expected = counts.sum() / counts.size
    return float(((counts - expected) ** 2 / expected).sum())


def ks_uniform_discrete(values: np.ndarray, sizes: np.ndarray, seed: int) -> float:
    """KS distance to U(0, 1) of (value + jitter) / size, for values uniform on {0 .. size - 1}."""
    jitter = np.random.default_rng(seed).random(values.shape)
    u = np.sort((values + jitter) / sizes)
    n = u.size
    return float(max((np.arange(1, n + 1) / n - u).max(), (u - np.arange(n) / n).max()))


# ---------------------------------------------------------------- Crop


def test_crop_output_is_eight_percent_smaller_rounded_to_nearest_pixel():
    assert Crop().output_shape((32, 1, 128, 128)) == (32, 1, 118, 118)  # 117.76 -> 118
    assert Crop().output_shape((3, 60, 80)) == (3, 55, 74)  # 55.2 -> 55, 73.6 -> 74
    assert Crop(0.5).output_shape((1, 1, 3, 5)) == (1, 1, 2, 3)  # halves round up
    assert Crop(0.9).output_shape((1, 1, 2, 2)) == (1, 1, 1, 1)  # never below one pixel
    out = Crop()(torch.zeros(4, 3, 60, 80), generator=generator(0))
    assert out.shape == (4, 3, 55, 74)


def test_crop_offsets_are_uniform_over_every_valid_position_and_independent():
    top, left = crop_offsets(Crop(), batch=500, chunks=6, height=128, width=128, seed=1)
    span = 128 - 118 + 1
    assert top.min() == 0 and top.max() == span - 1 and left.min() == 0 and left.max() == span - 1
    # chi-square, 0.1% critical values: 29.6 (10 dof), 173.6 (120 dof); generous bounds
    assert chi_square_uniform(np.bincount(top, minlength=span)) < 40
    assert chi_square_uniform(np.bincount(left, minlength=span)) < 40
    assert chi_square_uniform(np.bincount(top * span + left, minlength=span * span)) < 200


def test_crop_offsets_are_uniform_on_non_square_frames():
    top, left = crop_offsets(Crop(0.3), batch=1000, chunks=3, height=40, width=60, seed=2)
    # 40 -> 28 (13 offsets), 60 -> 42 (19 offsets)
    assert set(top) == set(range(13)) and set(left) == set(range(19))
    assert chi_square_uniform(np.bincount(top, minlength=13)) < 45
    assert chi_square_uniform(np.bincount(left, minlength=19)) < 55


def test_crop_copies_the_window_at_its_offset_for_every_channel():
    frames = coordinate_frames(16, 3, 30, 50)
    out = Crop(0.2)(frames, generator=generator(3))  # 24 x 40
    for b in range(16):
        flat = int(out[b, 0, 0, 0])
        top, left = flat // 50, flat % 50
        assert torch.equal(out[b], frames[b, :, top : top + 24, left : left + 40])


def test_crop_in_evaluation_mode_is_the_exact_center_crop():
    frames = torch.rand(5, 2, 60, 81)
    crop = Crop().eval()
    out = crop(frames)
    # 60 -> 55, 81 -> 75: offsets (5 // 2, 6 // 2)
    assert torch.equal(out, frames[:, :, 2:57, 3:78])
    assert out.shape[2:] == Crop().train()(frames, generator=generator(0)).shape[2:]


def test_crop_works_on_non_contiguous_input():
    base = torch.rand(6, 40, 30, 2)
    frames = base.permute(0, 3, 1, 2)  # [6, 2, 40, 30], not contiguous
    assert not frames.is_contiguous()
    assert torch.equal(Crop()(frames, generator=generator(4)), Crop()(frames.contiguous(), generator=generator(4)))


def test_crop_rejects_fractions_outside_the_open_unit_interval():
    for bad in (0, 1, -0.1, 1.5, "0.1", True, float("nan")):
        with pytest.raises(AugmentError, match=r"Crop fraction: expected a number in \(0, 1\), got"):
            Crop(bad)


# ---------------------------------------------------------------- Cutout


@pytest.fixture(scope="module")
def default_boxes():
    """Rectangles of 3,000 default cutouts on 100x100 frames."""
    return cutout_boxes(Cutout(), batch=500, chunks=6, height=100, width=100, seed=5)


def test_cutout_areas_stay_in_the_scale_range_and_reach_both_ends(default_boxes):
    area = default_boxes[:, 2] * default_boxes[:, 3] / 100**2
    slack = 0.01  # whole-pixel rounding of height and width
    assert area.min() >= 0.02 - slack and area.max() <= 0.33 + slack
    assert area.min() < 0.02 + 0.005 and area.max() > 0.33 - 0.01


def test_cutout_area_fraction_is_uniform_over_the_scale_range(default_boxes):
    area = default_boxes[:, 2] * default_boxes[:, 3] / 100**2
    bins = np.clip(((area - 0.02) / (0.33 - 0.02) * 10).astype(int), 0, 9)
    # 9 dof: 0.1% critical value 27.9
    assert chi_square_uniform(np.bincount(bins, minlength=10)) < 40


def test_cutout_aspects_stay_in_the_ratio_range_reach_both_ends_and_are_log_uniform(default_boxes):
    aspect = default_boxes[:, 2] / default_boxes[:, 3]  # height / width
    log_lo, log_hi = math.log(0.3), math.log(3.33)
    slack = 0.15  # rounding a narrow side of ~8 px moves the log aspect by up to ~0.1
    assert np.log(aspect).min() >= log_lo - slack and np.log(aspect).max() <= log_hi + slack
    assert np.log(aspect).min() < log_lo + 0.1 and np.log(aspect).max() > log_hi - 0.1
    # log-uniform treats r and 1/r alike: as many tall as wide rectangles
    # (uniform in r would give ~77% tall)
    tall, wide = (aspect > 1).mean(), (aspect < 1).mean()
    assert abs(tall - wide) < 0.06
    bins = np.clip(((np.log(aspect) - log_lo) / (log_hi - log_lo) * 10).astype(int), 0, 9)
    counts = np.bincount(bins, minlength=10) / aspect.size
    assert counts.min() > 0.04  # not degenerate: every tenth of the log range is used


def test_cutout_rectangles_fit_and_their_location_is_uniform(default_boxes):
    top, left, h, w = default_boxes.T
    assert (top >= 0).all() and (top + h <= 100).all() and (left >= 0).all() and (left + w <= 100).all()
    # touching each border happens
    assert (top == 0).any() and (top + h == 100).any() and (left == 0).any() and (left + w == 100).any()
    bound = 2.5 / math.sqrt(top.size)  # KS 0.1% critical value is 1.95 / sqrt(n)
    assert ks_uniform_discrete(top, 100 - h + 1, seed=0) < bound
    assert ks_uniform_discrete(left, 100 - w + 1, seed=1) < bound


def test_cutout_on_an_elongated_frame_keeps_areas_uniform_and_rectangles_inside():
    boxes = cutout_boxes(Cutout(), batch=1000, chunks=2, height=32, width=160, seed=6)
    top, left, h, w = boxes.T
    assert (top + h <= 32).all() and (left + w <= 160).all()
    area = h * w / (32 * 160)
    assert area.max() > 0.31 and area.min() < 0.025
    bins = np.clip(((area - 0.02) / 0.31 * 10).astype(int), 0, 9)
    assert chi_square_uniform(np.bincount(bins, minlength=10)) < 40


def test_cutout_fills_one_rectangle_shared_by_all_channels_and_keeps_the_rest():
    frames = torch.rand(64, 3, 24, 40) + 1.0  # never equal to the fill value
    cutout = Cutout(value=0.5)
    out = cutout(frames, generator=generator(7))
    top, left, h, w = cutout.sample(64, 24, 40, "cpu", generator(7))
    for b in range(64):
        inside = torch.zeros(24, 40, dtype=torch.bool)
        inside[top[b] : top[b] + h[b], left[b] : left[b] + w[b]] = True
        assert (out[b][:, inside] == 0.5).all()
        assert torch.equal(out[b][:, ~inside], frames[b][:, ~inside])


def test_cutout_default_fill_is_zero():
    out = Cutout()(torch.ones(8, 1, 32, 32), generator=generator(8))
    assert set(out.unique().tolist()) == {0.0, 1.0}


def test_cutout_with_a_fixed_scale_erases_that_area():
    boxes = cutout_boxes(Cutout(scale=(0.25, 0.25)), batch=300, chunks=1, height=64, width=64, seed=9)
    area = boxes[:, 2] * boxes[:, 3] / 64**2
    assert np.abs(area - 0.25).max() < 0.02


def test_cutout_in_evaluation_mode_is_the_identity_and_draws_nothing():
    frames = torch.rand(4, 2, 16, 16)
    g = generator(10)
    state = g.get_state()
    out = Cutout().eval()(frames, generator=g)
    assert torch.equal(out, frames) and out.data_ptr() != frames.data_ptr()
    assert torch.equal(g.get_state(), state)


def test_cutout_raises_when_the_largest_area_cannot_fit_the_frame():
    with pytest.raises(
        AugmentError, match=r"cannot fit in a 2x100 frame; expected max scale <= 0.06667 for this frame, got 0.33"
    ):
        Cutout()(torch.ones(1, 1, 2, 100), generator=generator(0))


@pytest.mark.parametrize(
    "arguments, message",
    [
        ({"scale": (0.3, 0.1)}, r"Cutout scale: expected 0 < min <= max <= 1, got \(0.3, 0.1\)"),
        ({"scale": (0.0, 0.2)}, r"Cutout scale: expected 0 < min <= max <= 1"),
        ({"scale": (0.1, 1.5)}, r"Cutout scale: expected 0 < min <= max <= 1"),
        ({"scale": 0.2}, r"Cutout scale: expected a \(min, max\) pair of numbers, got 0.2"),
        ({"ratio": (0.0, 2.0)}, r"Cutout ratio: expected 0 < min <= max"),
        ({"ratio": (3.0, 1.0)}, r"Cutout ratio: expected 0 < min <= max"),
        ({"value": float("nan")}, r"Cutout value: expected a finite number, got nan"),
    ],
)
def test_cutout_rejects_bad_arguments_saying_what_was_expected(arguments, message):
    with pytest.raises(AugmentError, match=message):
        Cutout(**arguments)


def test_cutout_accepts_yaml_style_lists_and_stores_tuples():
    cutout = Cutout(scale=[0.1, 0.2], ratio=[0.5, 2])
    assert cutout.scale == (0.1, 0.2) and cutout.ratio == (0.5, 2.0)


# ---------------------------------------------------------------- both


@pytest.mark.parametrize("operator", [Crop(), Cutout(), Compose([Crop(), Cutout()])], ids=repr)
def test_same_seed_gives_identical_output_and_another_seed_a_different_one(operator):
    frames = torch.rand(16, 2, 48, 64)
    first = operator(frames, generator=generator(11))
    assert torch.equal(first, operator(frames, generator=generator(11)))
    assert not torch.equal(first, operator(frames, generator=generator(12)))


def test_train_after_eval_is_random_again():
    frames = torch.rand(8, 1, 32, 32)
    crop = Crop().eval()
    assert not crop.training
    crop.train()
    assert crop.training
    assert not torch.equal(crop(frames, generator=generator(0)), crop(frames, generator=generator(1)))


def test_an_empty_batch_gives_an_empty_batch_of_the_output_shape():
    for operator in (Crop(), Cutout(), Compose([Crop(), Cutout()])):
        out = operator(torch.zeros(0, 2, 20, 30), generator=generator(0))
        assert out.shape == operator.output_shape((0, 2, 20, 30))


@pytest.mark.parametrize(
    "frames, message",
    [
        (torch.zeros(3, 16, 16), r"expected a 4-D floating tensor \[B, C, H, W\], got shape \(3, 16, 16\)"),
        (torch.zeros(1, 1, 16, 16, dtype=torch.uint8), r"got shape \(1, 1, 16, 16\) dtype torch.uint8"),
        (np.zeros((1, 1, 16, 16)), r"expected a torch.Tensor \[B, C, H, W\], got ndarray"),
    ],
)
@pytest.mark.parametrize("operator", [Crop(), Cutout()], ids=repr)
def test_bad_input_is_rejected_with_expected_and_got(operator, frames, message):
    with pytest.raises(AugmentError, match=message):
        operator(frames)


def test_a_generator_that_is_not_a_torch_generator_is_rejected():
    with pytest.raises(AugmentError, match="expected a torch.Generator, got int"):
        Crop()(torch.zeros(1, 1, 8, 8), generator=0)


def test_output_shape_rejects_shapes_without_channel_and_frame_size():
    with pytest.raises(AugmentError, match=r"expected \(B, C, H, W\) or \(C, H, W\)"):
        Crop().output_shape((16, 16))


@pytest.mark.skipif(not torch.cuda.is_available(), reason="needs CUDA (every behaviour is tested on CPU above)")
def test_operators_run_on_the_gpu_with_a_gpu_generator_and_reject_a_cpu_one():
    frames = torch.rand(32, 1, 128, 128, device="cuda")
    for operator in (Crop(), Cutout(), Compose([Crop(), Cutout()])):
        out = operator(frames, generator=generator(0, "cuda"))
        assert out.device == frames.device and out.shape == operator.output_shape(frames.shape)
        assert torch.equal(out, operator(frames, generator=generator(0, "cuda")))
        with pytest.raises(AugmentError, match="expected a generator on the input's device"):
            operator(frames, generator=generator(0))
    top, left, h, w = Cutout().sample(4000, 100, 100, "cuda", generator(1, "cuda"))
    assert bool(((top + h) <= 100).all()) and bool(((left + w) <= 100).all())


@pytest.mark.parametrize("op", [Crop(), Cutout(), Compose([Crop(), Cutout()])], ids=["crop", "cutout", "both"])
def test_cpu_slice_path_equals_the_vectorized_path(op):
    """CPU tensors take per-frame numpy slices; tensors needing gradients take the batched gather/mask."""
    x = torch.rand(16, 2, 40, 56, generator=torch.Generator().manual_seed(3))
    fast = op(x, generator=torch.Generator().manual_seed(11))
    vectorized = op(x.clone().requires_grad_(True), generator=torch.Generator().manual_seed(11))
    assert torch.equal(fast, vectorized.detach())


def test_an_infinite_aspect_bound_is_refused():
    with pytest.raises(AugmentError, match=r"Cutout ratio: expected 0 < min <= max \(finite\), got \(1.0, inf\)"):
        Cutout(ratio=(1.0, math.inf))


@pytest.mark.parametrize("operator", [Crop(), Cutout()], ids=["Crop", "Cutout"])
def test_a_bad_generator_names_the_operator_that_got_it(operator):
    name = type(operator).__name__
    with pytest.raises(AugmentError, match=rf"^{name} generator: expected a torch.Generator, got int$"):
        operator(torch.zeros(1, 1, 8, 8), generator=0)
    if isinstance(operator, Cutout):  # the rectangles alone, drawn without an image
        with pytest.raises(AugmentError, match=r"^Cutout generator: expected a torch.Generator, got str$"):
            operator.sample(2, 8, 8, "cpu", "seed")


def test_a_cutout_thinner_than_a_pixel_and_a_half_is_one_pixel_wide():
    """Tiny areas at the widest aspects round to one-pixel-wide rectangles (the clamp's floor is 1,
    not 2): a 0.1% area at aspect 10 on 32 x 32 is ~3.2 x 0.32 pixels."""
    cutout = Cutout(scale=(0.001, 0.001), ratio=(10.0, 10.0))
    _, _, rect_h, rect_w = cutout.sample(16, 32, 32, "cpu", generator(0))
    assert rect_w.tolist() == [1] * 16 and rect_h.tolist() == [3] * 16


def test_crop_returns_a_contiguous_nchw_batch_even_from_a_channels_last_one():
    frames = torch.rand(2, 3, 20, 20).to(memory_format=torch.channels_last)
    for training in (True, False):
        crop = Crop()
        crop.train(training)
        out = crop(frames, generator=generator(0))
        assert out.is_contiguous() and not out.is_contiguous(memory_format=torch.channels_last)
