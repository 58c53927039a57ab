"""Augmentation stacks from text specs: ``parse_stack("dyn:6+crop+cutout")``.

A spec is operators joined with ``+`` (used by ``policies train --augment SPEC``):

=========================== ==================================================
``none``                    no augmentation (only on its own)
``crop[:fraction]``         :class:`~augment.image.Crop`, 0 < fraction < 1, default 0.08
``cutout[:min-max]``        :class:`~augment.image.Cutout` with area fraction in
                            [min, max], 0 < min <= max <= 1, default 0.02-0.33
``dyn:N``                   N >= 0 pedestrians in training environments
``dyn:A-B``                 curriculum from A to B pedestrians, linear over the
                            first half of training (``total_steps // 2``), then B
=========================== ==================================================

Each operator appears at most once. The image operators form the stack's
:class:`~augment.image.Compose` in the order written (``cutout+crop`` erases
before cropping, ``crop+cutout`` crops first: they differ). The dynamic part is
kept apart: environments read it, networks never see it.

``str(stack)`` is the canonical spec: the dynamic part first, then the image
operators in their order, defaults left out, numbers written so they read back
exactly; ``parse_stack(str(s), total_steps=T) == s`` for every stack parsed with
``total_steps=T`` (T only matters for ``dyn:A-B``).
"""

from __future__ import annotations

import re
from dataclasses import dataclass, field
from typing import Sequence

from augment.dynamic import Constant, DynamicObstacles, Linear, ramp
from augment.image import AugmentError, Compose, Crop, Cutout, ImageOperator

OPERATOR_SYNTAX = (
    "none (no augmentation, only on its own)",
    "crop[:fraction] (0 < fraction < 1, default 0.08)",
    "cutout[:min_scale-max_scale] (area fractions, 0 < min <= max <= 1, default 0.02-0.33)",
    "dyn:N (N >= 0 pedestrians in training environments)",
    "dyn:A-B (curriculum from A to B pedestrians over the first half of training)",
)

_NUMBER = r"(?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?"
_FRACTION = re.compile(rf"^{_NUMBER}$")
_RANGE = re.compile(rf"^({_NUMBER})-({_NUMBER})$")
_COUNT = re.compile(r"^\d+$")
_COUNT_RANGE = re.compile(r"^(\d+)-(\d+)$")

_DEFAULT_CROP = Crop()
_DEFAULT_CUTOUT = Cutout()


class AugmentSpecError(AugmentError):
    """A bad augment spec; the message quotes the bad part and lists the valid operators."""

    def __init__(self, spec: str, part: str, problem: str) -> None:
        self.spec = spec
        self.part = part
        valid = "\n  ".join(OPERATOR_SYNTAX)
        super().__init__(
            f"bad augment spec {spec!r}: {part!r} {problem}\n"
            f"valid operators, joined with '+', each at most once:\n  {valid}"
        )


@dataclass
class AugmentStack:
    """An image pipeline plus the dynamic obstacle part, as written by one spec.

    Parameters
    ----------
    image : Compose of at most one Crop and one Cutout (default ratio and value),
        applied to observation batches ``[B, C, H, W]``; empty for no image augmentation.
    dynamic : DynamicObstacles with a Constant or a Linear schedule starting at
        step 0, or None for no pedestrians from the augmentation.

    Parts a spec cannot express raise :class:`AugmentSpecError`, so ``str`` is faithful.
    """

    image: Compose = field(default_factory=Compose)
    dynamic: DynamicObstacles | None = None

    def __post_init__(self) -> None:
        if not isinstance(self.image, Compose):
            raise AugmentError(f"AugmentStack image: expected a Compose, got {type(self.image).__name__}")
        if self.dynamic is not None and not isinstance(self.dynamic, DynamicObstacles):
            raise AugmentError(
                f"AugmentStack dynamic: expected DynamicObstacles or None, got {type(self.dynamic).__name__}"
            )
        # str() must write every part; check that each can be written.
        str(self)

    @property
    def training(self) -> bool:
        """True in training mode (image part random), False in evaluation mode."""
        return self.image.training

    def train(self, mode: bool = True) -> "AugmentStack":
        """Set the image part's mode (``mode=False``: evaluation); returns self."""
        self.image.train(mode)
        return self

    def eval(self) -> "AugmentStack":
        """Set the image part to evaluation mode; returns self."""
        return self.train(False)

    def output_shape(self, input_shape: Sequence[int]) -> tuple[int, ...]:
        """Image part's output shape for ``(B, C, H, W)`` or ``(C, H, W)``."""
        return self.image.output_shape(input_shape)

    def __str__(self) -> str:
        parts = [] if self.dynamic is None else [_dynamic_spec(self.dynamic)]
        seen: set[str] = set()
        for operator in self.image.operators:
            text = _image_spec(operator)
            name = text.split(":", 1)[0]
            if name in seen:
                raise AugmentSpecError(repr(self), name, "appears twice; a spec holds each operator at most once")
            seen.add(name)
            parts.append(text)
        return "+".join(parts) if parts else "none"


def parse_stack(spec: str, total_steps: int | None = None) -> AugmentStack:
    """Build the stack a spec describes (syntax in the module docstring).

    Parameters
    ----------
    spec : e.g. ``"dyn:6+crop+cutout"``, ``"crop:0.1"``, ``"dyn:0-12+cutout:0.05-0.2"``, ``"none"``.
        Whitespace around parts is ignored.
    total_steps : int >= 1, training length in the trainer's step unit; needed
        only by ``dyn:A-B``, which ramps over steps ``0 .. max(1, total_steps // 2)``.

    Raises
    ------
    AugmentSpecError
        For an empty spec or part, an unknown or repeated operator, ``none``
        with others, a bad argument, or ``dyn:A-B`` without ``total_steps``.
    """
    if not isinstance(spec, str):
        raise AugmentSpecError(repr(spec), repr(spec), f"is a {type(spec).__name__}; expected a string")
    if total_steps is not None and (
        isinstance(total_steps, bool) or not isinstance(total_steps, int) or total_steps < 1
    ):
        raise AugmentError(f"parse_stack total_steps: expected an integer >= 1 or None, got {total_steps!r}")
    parts = [part.strip() for part in spec.split("+")]
    if parts == [""]:
        raise AugmentSpecError(spec, spec, "is empty; use 'none' for no augmentation")
    operators: list[ImageOperator] = []
    dynamic: DynamicObstacles | None = None
    seen: set[str] = set()
    for part in parts:
        name, _, argument = part.partition(":")
        if part == "":
            raise AugmentSpecError(spec, part, "is an empty part (two '+' in a row or a '+' at an end)")
        if name in seen:
            raise AugmentSpecError(spec, part, f"repeats {name!r}; each operator may appear at most once")
        seen.add(name)
        if name == "none":
            if ":" in part:
                raise AugmentSpecError(spec, part, "takes no argument; write 'none'")
            if len(parts) > 1:
                raise AugmentSpecError(spec, part, "must stand alone (write the other operators without it)")
        elif name == "crop":
            operators.append(_parse_crop(spec, part, argument))
        elif name == "cutout":
            operators.append(_parse_cutout(spec, part, argument))
        elif name == "dyn":
            dynamic = _parse_dynamic(spec, part, argument, total_steps)
        else:
            raise AugmentSpecError(spec, part, "is not an operator")
    return AugmentStack(image=Compose(operators), dynamic=dynamic)


def _parse_crop(spec: str, part: str, argument: str) -> Crop:
    if not argument and ":" not in part:
        return Crop()
    if not _FRACTION.match(argument):
        raise AugmentSpecError(spec, part, "needs a fraction: crop:F with 0 < F < 1, e.g. crop:0.08")
    try:
        return Crop(float(argument))
    except AugmentError as error:
        raise AugmentSpecError(spec, part, f"has a bad fraction ({error})") from None


def _parse_cutout(spec: str, part: str, argument: str) -> Cutout:
    if not argument and ":" not in part:
        return Cutout()
    match = _RANGE.match(argument)
    if not match:
        raise AugmentSpecError(spec, part, "needs an area range: cutout:MIN-MAX, e.g. cutout:0.02-0.33")
    try:
        return Cutout(scale=(float(match.group(1)), float(match.group(2))))
    except AugmentError as error:
        raise AugmentSpecError(spec, part, f"has a bad area range ({error})") from None


def _parse_dynamic(spec: str, part: str, argument: str, total_steps: int | None) -> DynamicObstacles:
    if _COUNT.match(argument):
        return DynamicObstacles(count=int(argument))
    match = _COUNT_RANGE.match(argument)
    if not match:
        raise AugmentSpecError(
            spec, part, "needs a pedestrian count: dyn:N or dyn:A-B with whole numbers >= 0, e.g. dyn:6, dyn:0-12"
        )
    if total_steps is None:
        raise AugmentSpecError(
            spec, part, "is a curriculum and needs the training length: parse_stack(spec, total_steps=...)"
        )
    return DynamicObstacles(schedule=ramp(int(match.group(1)), int(match.group(2)), total_steps))


def _image_spec(operator: ImageOperator) -> str:
    if isinstance(operator, Crop):
        return "crop" if operator == _DEFAULT_CROP else f"crop:{operator.fraction!r}"
    if isinstance(operator, Cutout):
        if operator.ratio != _DEFAULT_CUTOUT.ratio or operator.value != _DEFAULT_CUTOUT.value:
            raise AugmentSpecError(
                repr(operator), "cutout", "has a ratio or fill value a spec cannot express (only the area range)"
            )
        if operator == _DEFAULT_CUTOUT:
            return "cutout"
        return f"cutout:{operator.scale[0]!r}-{operator.scale[1]!r}"
    raise AugmentSpecError(repr(operator), type(operator).__name__, "cannot be written as a spec operator")


def _dynamic_spec(dynamic: DynamicObstacles) -> str:
    schedule = dynamic.schedule
    if isinstance(schedule, Constant):
        return f"dyn:{schedule.count}"
    if isinstance(schedule, Linear) and schedule.start_step == 0:
        return f"dyn:{schedule.start}-{schedule.end}"
    raise AugmentSpecError(repr(dynamic), "dyn", "has a schedule a spec cannot express (dyn:A-B ramps from step 0)")
