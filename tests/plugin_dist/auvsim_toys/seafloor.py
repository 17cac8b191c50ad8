"""A toy sea floor: two superposed sinusoids."""

from __future__ import annotations

import math
from typing import Literal

from auvsim import seafloor
from auvsim.seafloor import ProfileFloor, pack_profile
from auvsim.seafloor.spec import SeaFloorSpec


class TwoWavesSpec(SeaFloorSpec):
    model: Literal["toy_two_waves"]
    amplitudes_m: list[float] = [3.0, 1.0]
    wavelengths_m: list[float] = [400.0, 90.0]


def two_waves(spec, base_dir):
    return ProfileFloor(
        pack_profile(harmonics=[(a, 2 * math.pi / lam) for a, lam in zip(spec.amplitudes_m, spec.wavelengths_m)])
    )


seafloor.register("toy_two_waves", TwoWavesSpec, two_waves)
