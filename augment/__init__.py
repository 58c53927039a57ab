"""Augmentations for visual navigation training (torch only; imports no other dynnav package).

Image operators on batches ``[B, C, H, W]`` (CPU or GPU), called as
``op(x, generator=g)`` with a ``torch.Generator`` on the data's device:

- :class:`Crop` - random crop 8% smaller per side (RAD); center crop in evaluation.
- :class:`Cutout` - one black rectangle per frame (random erasing); identity in evaluation.
- :class:`Compose` - operators in order; ``Compose([Crop(), Cutout()])`` is Crop&Cutout.

Dynamic obstacle augmentation (pedestrians in training environments only):
:class:`DynamicObstacles` with a :class:`Constant` or :class:`Linear` schedule.

Specs as used by ``policies train --augment SPEC``: :func:`parse_stack` returns an
:class:`AugmentStack` (``.image`` a Compose, ``.dynamic`` DynamicObstacles or None).
Errors: :class:`AugmentError` (bad argument or input), :class:`AugmentSpecError` (bad spec);
both are ``ValueError``.
"""

from augment.dynamic import Constant, DynamicObstacles, Linear, Schedule, ramp
from augment.image import AugmentError, Compose, Crop, Cutout, ImageOperator
from augment.stack import OPERATOR_SYNTAX, AugmentSpecError, AugmentStack, parse_stack

__all__ = [
    "AugmentError",
    "AugmentSpecError",
    "AugmentStack",
    "Compose",
    "Constant",
    "Crop",
    "Cutout",
    "DynamicObstacles",
    "ImageOperator",
    "Linear",
    "OPERATOR_SYNTAX",
    "Schedule",
    "parse_stack",
    "ramp",
]
