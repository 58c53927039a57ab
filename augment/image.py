"""Batched image augmentations on torch tensors: Crop, Cutout and Compose.

Every operator maps a float tensor ``x : [B, C, H, W]`` (any float dtype, CPU or
GPU) to a new tensor on the same device with the same dtype. Each frame (batch
row) gets its own random draw; all channels of a frame share it. The input is
never modified and the output never shares memory with it.

Randomness
----------
The generator is a call argument: ``y = op(x, generator=g)``, where ``g`` is a
``torch.Generator`` on the device of ``x`` (a mismatch raises
:class:`AugmentError`). Same generator state -> same output, bit for bit, on a
given device. Without a generator, training-mode draws come from torch's global
default generator of that device and are reproducible only through
``torch.manual_seed``; pass one whenever results must be repeatable. Evaluation
mode draws nothing (the generator is left untouched) and is deterministic with
or without one.

Modes
-----
Operators start in training mode. ``op.eval()`` switches to evaluation mode:
Crop takes the center crop (same output size as in training), Cutout is the
identity. ``op.train()`` switches back. Both return the operator.

Shapes
------
``op.output_shape(shape)`` gives the output shape for an input shape
``(B, C, H, W)`` or ``(C, H, W)`` without touching data, so networks can be
built before the first frame. It is the same in both modes.

Speed
-----
The random draws are batched tensors on the data's device. Applying them is a
single vectorized gather / mask on GPUs and for tensors that need gradients; on
CPU (float16/32/64) each frame is one slice copy or fill through a numpy view,
which measured 3-4x faster than the vectorized form at 32 x 128 x 128 (the
per-element cost of torch's CPU kernels dominates there). Both give identical
results.
"""

from __future__ import annotations

import math
from abc import ABC, abstractmethod
from dataclasses import dataclass, field
from typing import Sequence

import torch

#: dtypes Cutout fills through a numpy view on CPU (numpy has no bfloat16).
_NUMPY_FILL_DTYPES = (torch.float16, torch.float32, torch.float64)


class AugmentError(ValueError):
    """Bad operator argument or bad input tensor; the message states expected vs got."""


class ImageOperator(ABC):
    """An image augmentation on batches ``[B, C, H, W]`` with train/eval modes.

    Subclasses implement :meth:`_apply` (checked input, generator or None) and
    :meth:`_output_hw`; the base class checks inputs, devices and modes.
    """

    _training: bool = True

    @property
    def training(self) -> bool:
        """True in training mode (random), False in evaluation mode (deterministic)."""
        return self._training

    def train(self, mode: bool = True) -> "ImageOperator":
        """Set training mode (``mode=False`` is evaluation mode); returns self."""
        self._training = bool(mode)
        return self

    def eval(self) -> "ImageOperator":
        """Set evaluation mode; returns self."""
        return self.train(False)

    def __call__(self, x: torch.Tensor, *, generator: torch.Generator | None = None) -> torch.Tensor:
        """Augment a batch.

        Parameters
        ----------
        x : [B, C, H, W] floating tensor, any device; left unchanged.
        generator : torch.Generator on ``x.device``, or None (global default
            generator in training mode; not reproducible unless globally seeded).

        Returns
        -------
        [B, C, H', W'] tensor, same dtype and device as ``x``, with
        ``(H', W') = output_shape(x.shape)[-2:]``; new memory.
        """
        name = type(self).__name__
        if not isinstance(x, torch.Tensor):
            raise AugmentError(f"{name} input: expected a torch.Tensor [B, C, H, W], got {type(x).__name__}")
        if x.dim() != 4 or not x.is_floating_point():
            raise AugmentError(
                f"{name} input: expected a 4-D floating tensor [B, C, H, W], got shape {tuple(x.shape)} dtype {x.dtype}"
            )
        if x.shape[2] < 1 or x.shape[3] < 1:
            raise AugmentError(f"{name} input: expected H >= 1 and W >= 1, got shape {tuple(x.shape)}")
        if generator is not None:
            _check_generator(generator, x.device, name)
        return self._apply(x, generator)

    def output_shape(self, input_shape: Sequence[int]) -> tuple[int, ...]:
        """Output shape for ``input_shape`` = ``(B, C, H, W)`` or ``(C, H, W)``; same length back."""
        shape = _check_shape(input_shape, type(self).__name__)
        height, width = self._output_hw(shape[-2], shape[-1])
        return shape[:-2] + (height, width)

    @abstractmethod
    def _apply(self, x: torch.Tensor, generator: torch.Generator | None) -> torch.Tensor:
        """Augment a checked batch; must return new memory."""

    @abstractmethod
    def _output_hw(self, height: int, width: int) -> tuple[int, int]:
        """Output (height, width) in pixels for an input of (height, width)."""


@dataclass
class Crop(ImageOperator):
    """Random crop, ``fraction`` smaller in height and width (RAD, Laskin et al. 2020).

    The crop is ``round(H * (1 - fraction))`` by ``round(W * (1 - fraction))``
    pixels (half rounds up, at least 1), so the aspect ratio is kept up to
    rounding: 128x128 -> 118x118 with the paper's 8%. Training mode places it at
    an offset drawn uniformly from every valid integer position, independently
    for top and left and for each frame. Evaluation mode takes the center crop
    (offset ``(H - h) // 2``, ``(W - w) // 2``), so shapes match between modes.

    Parameters
    ----------
    fraction : float in (0, 1), default 0.08 (paper). Relative size reduction per side.
    """

    fraction: float = 0.08

    def __post_init__(self) -> None:
        self.fraction = _check_fraction(self.fraction, "Crop fraction")
        self._training = True

    def _output_hw(self, height: int, width: int) -> tuple[int, int]:
        keep = 1.0 - self.fraction
        return max(1, math.floor(height * keep + 0.5)), max(1, math.floor(width * keep + 0.5))

    def _apply(self, x: torch.Tensor, generator: torch.Generator | None) -> torch.Tensor:
        batch, channels, height, width = x.shape
        out_h, out_w = self._output_hw(height, width)
        if not self.training:
            top, left = (height - out_h) // 2, (width - out_w) // 2
            return x[:, :, top : top + out_h, left : left + out_w].clone(memory_format=torch.contiguous_format)
        device = x.device
        top = torch.randint(0, height - out_h + 1, (batch,), generator=generator, device=device)
        left = torch.randint(0, width - out_w + 1, (batch,), generator=generator, device=device)
        if device.type == "cpu" and x.dtype in _NUMPY_FILL_DTYPES and not x.requires_grad:
            # CPU: one slice copy per frame through numpy views (~3x faster than the gather below)
            out = torch.empty((batch, channels, out_h, out_w), dtype=x.dtype)
            source, target = x.detach().numpy(), out.numpy()
            for i, (t, left_px) in enumerate(zip(top.tolist(), left.tolist())):
                target[i] = source[i, :, t : t + out_h, left_px : left_px + out_w]
            return out
        # every window as a view [B, C, H - out_h + 1, W - out_w + 1, out_h, out_w] (no copy);
        # indexing it with one (top, left) per frame copies the chosen windows: [B, C, out_h, out_w]
        windows = x.unfold(2, out_h, 1).unfold(3, out_w, 1)
        return windows[torch.arange(batch, device=device), :, top, left]


@dataclass
class Cutout(ImageOperator):
    """Random erasing (Zhong et al. 2020): one filled rectangle per frame.

    Sampling, per frame (all channels share the rectangle):

    1. area fraction ``s ~ Uniform(scale)``, relative to ``H * W``;
    2. aspect ``r = height / width``, log-uniform over ``ratio`` restricted to
       the aspects for which a rectangle of area ``s * H * W`` fits in the frame,
       ``s * H / W <= r <= H / (s * W)``;
    3. size ``h = round(sqrt(s * H * W * r))``, ``w = round(sqrt(s * H * W / r))``
       (at least 1 pixel), then the top-left corner uniform over all positions
       where the rectangle fits.

    Why log-uniform: the paper's range [0.3, 3.33] is symmetric under
    ``r -> 1/r``; log-uniform draws tall and wide rectangles equally often (as
    torchvision's RandomErasing), whereas uniform in ``r`` would make about 77%
    of them taller than wide. (Zhong et al.'s paper and reference code draw
    ``r`` uniformly; log-uniform is a deliberate difference.)

    Why restrict the aspect instead of rejecting the whole draw: Zhong et al.
    redraw (s, r) until the rectangle fits. Redrawing only ``r`` given ``s`` is
    the same as rejection sampling of the aspect, keeps the area fraction exactly
    uniform over ``scale`` (so both ends are reached), needs no data-dependent
    loop (nothing to synchronize on a GPU), and never silently skips a frame.
    On a square frame with the defaults only ``s > 0.30`` loses the most extreme
    aspects (a 0.33 x 3.33 rectangle would be 1.05 frames tall). A frame so
    elongated that the largest area cannot fit at any allowed aspect raises
    :class:`AugmentError`. Areas and aspects are those before rounding to whole
    pixels; on small frames the realized ones differ by that rounding.

    Parameters
    ----------
    scale : (min, max) area fraction, 0 < min <= max <= 1; default (0.02, 0.33) (paper).
    ratio : (min, max) aspect height/width, 0 < min <= max; default (0.3, 3.33) (paper).
    value : fill value, finite, default 0.0 (black / zero depth).
    """

    scale: tuple[float, float] = (0.02, 0.33)
    ratio: tuple[float, float] = (0.3, 3.33)
    value: float = 0.0

    def __post_init__(self) -> None:
        low, high = _check_pair(self.scale, "Cutout scale")
        if not (0.0 < low <= high <= 1.0):
            raise AugmentError(f"Cutout scale: expected 0 < min <= max <= 1, got {self.scale!r}")
        self.scale = (low, high)
        low, high = _check_pair(self.ratio, "Cutout ratio")
        if not (0.0 < low <= high < math.inf):
            raise AugmentError(f"Cutout ratio: expected 0 < min <= max (finite), got {self.ratio!r}")
        self.ratio = (low, high)
        if isinstance(self.value, bool) or not isinstance(self.value, (int, float)) or not math.isfinite(self.value):
            raise AugmentError(f"Cutout value: expected a finite number, got {self.value!r}")
        self.value = float(self.value)
        self._training = True

    def _output_hw(self, height: int, width: int) -> tuple[int, int]:
        return height, width

    def _apply(self, x: torch.Tensor, generator: torch.Generator | None) -> torch.Tensor:
        if not self.training:
            return x.clone(memory_format=torch.contiguous_format)
        batch, _, height, width = x.shape
        top, left, rect_h, rect_w = self.sample(batch, height, width, x.device, generator)
        if x.device.type == "cpu" and x.dtype in _NUMPY_FILL_DTYPES and not x.requires_grad:
            # CPU: filling one slice per frame through a numpy view is ~4x faster than building a
            # [B, 1, H, W] mask (torch's per-element cost dominates at these sizes); same result
            out = x.clone(memory_format=torch.contiguous_format)
            view = out.numpy()
            for i, (t, left_px, h, w) in enumerate(zip(top.tolist(), left.tolist(), rect_h.tolist(), rect_w.tolist())):
                view[i, :, t : t + h, left_px : left_px + w] = self.value
            return out
        rows = torch.arange(height, device=x.device)
        cols = torch.arange(width, device=x.device)
        # 0/1 row and column indicators, their outer product is the rectangle (uint8 is faster than bool)
        in_rows = ((rows >= top[:, None]) & (rows < (top + rect_h)[:, None])).to(torch.uint8)  # [B, H]
        in_cols = ((cols >= left[:, None]) & (cols < (left + rect_w)[:, None])).to(torch.uint8)  # [B, W]
        mask = (in_rows[:, None, :, None] * in_cols[:, None, None, :]).bool()  # [B, 1, H, W]
        return torch.where(mask, self.value, x)

    def sample(
        self,
        batch: int,
        height: int,
        width: int,
        device: torch.device | str = "cpu",
        generator: torch.Generator | None = None,
    ) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor, torch.Tensor]:
        """Draw the rectangles that a training-mode call would erase.

        Returns ``(top, left, rect_height, rect_width)``, each ``[batch]`` int64
        pixels on ``device``, with ``0 <= top``, ``top + rect_height <= height``
        (likewise for width). Uses the generator exactly as :meth:`__call__`.
        """
        if generator is not None:
            _check_generator(generator, torch.device(device), "Cutout")
        self._check_fits(height, width)
        area = float(height * width)
        u = torch.rand((batch, 4), generator=generator, device=device, dtype=torch.float64)
        low, high = self.scale
        s = low + (high - low) * u[:, 0]
        log_lo = torch.clamp(torch.log(s * (height / width)), min=math.log(self.ratio[0]))
        log_hi = torch.clamp(torch.log((height / width) / s), max=math.log(self.ratio[1]))
        log_r = log_lo + (log_hi - log_lo) * u[:, 1]
        side = torch.sqrt(s * area)
        rect_h = torch.floor(side * torch.exp(0.5 * log_r) + 0.5).clamp(1, height).long()
        rect_w = torch.floor(side * torch.exp(-0.5 * log_r) + 0.5).clamp(1, width).long()
        top = torch.floor(u[:, 2] * (height - rect_h + 1)).long().clamp(max=height - rect_h)
        left = torch.floor(u[:, 3] * (width - rect_w + 1)).long().clamp(max=width - rect_w)
        return top, left, rect_h, rect_w

    def _check_fits(self, height: int, width: int) -> None:
        """Raise if the largest area fraction fits in no allowed aspect on this frame."""
        largest = min(1.0, self.ratio[1] * width / height, height / (self.ratio[0] * width))
        if self.scale[1] > largest * (1.0 + 1e-9):
            raise AugmentError(
                f"Cutout: a rectangle of area fraction {self.scale[1]} with aspect (height/width) in "
                f"{list(self.ratio)} cannot fit in a {height}x{width} frame; expected max scale "
                f"<= {largest:.4g} for this frame, got {self.scale[1]}"
            )


@dataclass
class Compose(ImageOperator):
    """Operators applied in order: ``Compose([Crop(), Cutout()])`` is the paper's Crop&Cutout.

    ``train()`` / ``eval()`` set the mode of every operator inside. The one
    generator is passed to each operator in turn. An empty Compose is the
    identity (returns a copy).

    Parameters
    ----------
    operators : sequence of ImageOperator, applied first to last.
    """

    operators: tuple[ImageOperator, ...] = field(default_factory=tuple)

    def __post_init__(self) -> None:
        if isinstance(self.operators, ImageOperator) or not isinstance(self.operators, (list, tuple)):
            raise AugmentError(
                f"Compose operators: expected a list of image operators, got {type(self.operators).__name__}"
            )
        for position, operator in enumerate(self.operators):
            if not isinstance(operator, ImageOperator):
                raise AugmentError(
                    f"Compose operators[{position}]: expected an ImageOperator (Crop, Cutout, Compose), "
                    f"got {type(operator).__name__}"
                )
        self.operators = tuple(self.operators)
        self._training = True

    def train(self, mode: bool = True) -> "Compose":
        """Set training mode (``mode=False``: evaluation) here and in every operator; returns self."""
        for operator in self.operators:
            operator.train(mode)
        self._training = bool(mode)
        return self

    def _output_hw(self, height: int, width: int) -> tuple[int, int]:
        for operator in self.operators:
            height, width = operator._output_hw(height, width)
        return height, width

    def _apply(self, x: torch.Tensor, generator: torch.Generator | None) -> torch.Tensor:
        if not self.operators:
            return x.clone(memory_format=torch.contiguous_format)
        for operator in self.operators:
            x = operator(x, generator=generator)
        return x


def _check_fraction(value: object, label: str) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not (0.0 < value < 1.0):
        raise AugmentError(f"{label}: expected a number in (0, 1), got {value!r}")
    return float(value)


def _check_pair(value: object, label: str) -> tuple[float, float]:
    if (
        not isinstance(value, (list, tuple))
        or len(value) != 2
        or any(isinstance(v, bool) or not isinstance(v, (int, float)) for v in value)
    ):
        raise AugmentError(f"{label}: expected a (min, max) pair of numbers, got {value!r}")
    return float(value[0]), float(value[1])


def _check_shape(input_shape: Sequence[int], name: str) -> tuple[int, ...]:
    try:
        shape = tuple(int(n) for n in input_shape)
    except (TypeError, ValueError):
        raise AugmentError(f"{name}.output_shape: expected (B, C, H, W) or (C, H, W) ints, got {input_shape!r}")
    if len(shape) not in (3, 4) or any(n < 0 for n in shape) or shape[-1] < 1 or shape[-2] < 1:
        raise AugmentError(
            f"{name}.output_shape: expected (B, C, H, W) or (C, H, W) with H, W >= 1, got {tuple(input_shape)}"
        )
    return shape


def _check_generator(generator: torch.Generator, device: torch.device, name: str) -> None:
    if not isinstance(generator, torch.Generator):
        raise AugmentError(f"{name} generator: expected a torch.Generator, got {type(generator).__name__}")
    if _device_key(generator.device) != _device_key(device):
        raise AugmentError(
            f"{name} generator: expected a generator on the input's device {device}, got one on "
            f"{generator.device}; create it with torch.Generator(device=x.device)"
        )


def _device_key(device: torch.device) -> tuple[str, int]:
    index = device.index
    if index is None and device.type == "cuda":
        index = torch.cuda.current_device()
    return device.type, index or 0
