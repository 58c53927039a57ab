"""Shared checker run over every image operator and the image part of parsed stacks."""

import pytest
import torch

from augment import Compose, Crop, Cutout, ImageOperator, parse_stack

OPERATORS = {
    "crop": lambda: Crop(),
    "crop-0.3": lambda: Crop(0.3),
    "cutout": lambda: Cutout(),
    "cutout-fixed-scale": lambda: Cutout(scale=(0.1, 0.1), value=-1.0),
    "compose-crop-cutout": lambda: Compose([Crop(), Cutout()]),
    "compose-nested": lambda: Compose([Cutout(), Compose([Crop(0.2)])]),
    "compose-empty": lambda: Compose([]),
    "stack-crop": lambda: parse_stack("crop").image,
    "stack-dyn-crop-cutout": lambda: parse_stack("dyn:6+crop+cutout").image,
    "stack-cutout-crop": lambda: parse_stack("cutout:0.05-0.2+crop:0.1").image,
    "stack-curriculum": lambda: parse_stack("dyn:0-12+cutout", total_steps=100).image,
    "stack-none": lambda: parse_stack("none").image,
}
SHAPES = [(4, 1, 32, 32), (3, 3, 24, 40)]
DTYPES = [torch.float32, torch.float64, torch.float16]


def check_operator(operator: ImageOperator, frames: torch.Tensor) -> None:
    """The contract every image operator keeps, in training and evaluation mode."""
    original = frames.clone()
    g = torch.Generator(device=frames.device)

    # training mode
    assert operator.train() is operator and operator.training
    out = operator(frames, generator=g.manual_seed(0))
    assert tuple(out.shape) == operator.output_shape(frames.shape)
    assert operator.output_shape(frames.shape[1:]) == tuple(out.shape[1:])
    assert out.dtype == frames.dtype and out.device == frames.device
    assert out.data_ptr() != frames.data_ptr() or out.numel() == 0
    assert torch.equal(frames, original), "input modified"
    assert torch.equal(out, operator(frames, generator=g.manual_seed(0))), "same seed, different output"

    # evaluation mode: deterministic without a generator, same shape as training
    assert operator.eval() is operator and not operator.training
    first = operator(frames)
    assert torch.equal(first, operator(frames))
    assert torch.equal(first, operator(frames, generator=g.manual_seed(123)))
    assert first.shape == out.shape and first.dtype == frames.dtype
    assert torch.equal(frames, original), "input modified in evaluation mode"
    operator.train()


@pytest.mark.parametrize("dtype", DTYPES, ids=str)
@pytest.mark.parametrize("shape", SHAPES, ids=str)
@pytest.mark.parametrize("name", OPERATORS)
def test_operator_keeps_the_shared_contract(name, shape, dtype):
    frames = torch.rand(shape, generator=torch.Generator().manual_seed(1)).to(dtype) + 0.5
    check_operator(OPERATORS[name](), frames)


@pytest.mark.skipif(not torch.cuda.is_available(), reason="needs CUDA (the CPU cases above cover every operator)")
@pytest.mark.parametrize("name", OPERATORS)
def test_operator_keeps_the_shared_contract_on_the_gpu(name):
    frames = torch.rand(8, 1, 64, 64, device="cuda") + 0.5
    check_operator(OPERATORS[name](), frames)
