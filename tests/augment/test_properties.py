"""Laws of Crop, Cutout and Compose for arbitrary batches, dtypes, settings and seeds (hypothesis).

Crop returns, per frame, one window of the input of the size ``output_shape`` gives; Cutout returns the
input with one rectangle (the one :meth:`Cutout.sample` draws) set to the fill value. So both keep the
dtype and the value range (Cutout's widened by the fill value only); the same generator seed gives the
same output, and the CPU's per-frame numpy path equals the vectorized path (taken for tensors that
need gradients and for bfloat16).
"""

from __future__ import annotations

import torch
from hypothesis import given, settings
from hypothesis import strategies as st

from augment import Compose, Crop, Cutout

FAST = settings(max_examples=40)
DTYPES = st.sampled_from([torch.float16, torch.float32, torch.float64, torch.bfloat16])
SEEDS = st.integers(0, 2**63 - 1)


@st.composite
def batches(draw) -> torch.Tensor:
    """A [B, C, H, W] tensor of any float dtype, values spread over a drawn interval (negative too)."""
    shape = (draw(st.integers(1, 3)), draw(st.integers(1, 2)), draw(st.integers(4, 20)), draw(st.integers(4, 20)))
    low = draw(st.floats(-100.0, 100.0))
    span = draw(st.floats(0.0, 100.0))
    values = torch.rand(shape, generator=torch.Generator().manual_seed(draw(SEEDS)), dtype=torch.float64)
    return (low + span * values).to(draw(DTYPES))


def generator(seed: int) -> torch.Generator:
    return torch.Generator().manual_seed(seed)


def vectorized(operator, x: torch.Tensor, seed: int) -> torch.Tensor:
    """The operator's output through the gather / mask path (a tensor that needs gradients)."""
    return operator(x.clone().requires_grad_(), generator=generator(seed)).detach()


@FAST
@given(x=batches(), fraction=st.floats(0.001, 0.999), seed=SEEDS)
def test_crop_returns_one_window_of_each_frame_in_the_promised_shape(x, fraction, seed):
    before = x.clone()
    crop = Crop(fraction)
    out = crop(x, generator=generator(seed))
    assert tuple(out.shape) == crop.output_shape(tuple(x.shape)) and out.dtype == x.dtype
    assert torch.equal(x, before) and out.data_ptr() != x.data_ptr()
    height, width = out.shape[-2:]
    for frame, window in zip(x, out):
        offsets = [
            (top, left)
            for top in range(x.shape[2] - height + 1)
            for left in range(x.shape[3] - width + 1)
            if torch.equal(window, frame[:, top : top + height, left : left + width])
        ]
        assert offsets, "the crop is no window of its frame"
    assert out.min() >= x.min() and out.max() <= x.max()
    assert torch.equal(out, crop(x, generator=generator(seed)))  # seeded replay
    assert torch.equal(out, vectorized(crop, x, seed))
    center = crop.eval()(x, generator=generator(seed + 1 if seed < 2**63 - 1 else 0))
    top, left = (x.shape[2] - height) // 2, (x.shape[3] - width) // 2
    assert torch.equal(center, x[:, :, top : top + height, left : left + width])


@FAST
@given(
    x=batches(),
    value=st.floats(-1000.0, 1000.0),
    scale=st.tuples(st.floats(0.01, 0.33), st.floats(0.01, 0.33)).map(sorted),
    seed=SEEDS,
)
def test_cutout_fills_exactly_the_sampled_rectangle_and_keeps_every_other_pixel(x, value, scale, seed):
    before = x.clone()
    cutout = Cutout(scale=tuple(scale), value=value)
    out = cutout(x, generator=generator(seed))
    assert out.shape == x.shape and out.dtype == x.dtype
    assert torch.equal(x, before) and out.data_ptr() != x.data_ptr()
    batch, _, height, width = x.shape
    tops, lefts, heights, widths = cutout.sample(batch, height, width, generator=generator(seed))
    fill = torch.tensor(value, dtype=x.dtype)
    for i in range(batch):
        top, left, h, w = int(tops[i]), int(lefts[i]), int(heights[i]), int(widths[i])
        assert 0 <= top and top + h <= height and 0 <= left and left + w <= width and h >= 1 and w >= 1
        inside = torch.zeros(height, width, dtype=torch.bool)
        inside[top : top + h, left : left + w] = True
        assert torch.all(out[i][:, inside] == fill)
        assert torch.equal(out[i][:, ~inside], x[i][:, ~inside])
    assert out.min() >= torch.minimum(x.min(), fill) and out.max() <= torch.maximum(x.max(), fill)
    assert torch.equal(out, cutout(x, generator=generator(seed)))  # seeded replay
    assert torch.equal(out, vectorized(cutout, x, seed))
    assert torch.equal(cutout.eval()(x), x)


@FAST
@given(x=batches(), seed=SEEDS)
def test_crop_then_cutout_replays_bit_for_bit_and_a_generator_moves_on_between_draws(x, seed):
    stack = Compose([Crop(), Cutout()])
    out = stack(x, generator=generator(seed))
    assert tuple(out.shape) == stack.output_shape(tuple(x.shape)) and out.dtype == x.dtype
    assert torch.equal(out, stack(x, generator=generator(seed)))
    again = generator(seed)
    first = Cutout().sample(8, 20, 20, generator=again)
    second = Cutout().sample(8, 20, 20, generator=again)  # the generator moved on: new rectangles
    assert any(not torch.equal(a, b) for a, b in zip(first, second))
