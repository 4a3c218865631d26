"""On-demand reports of the emulators' physics (`python -m tests.fidelity.NAME`); not part of the suite."""
from __future__ import annotations

from typing import Iterator, Optional, Sequence

import numpy as np

from sensors.camera import DepthCamera
from sensors.frame import RIPE, RGBDFrame
from sensors.motion import frames_at
from sensors.registry import open_platform


def farm_frames(camera: DepthCamera, seed: int,
                positions: Sequence[float]) -> Iterator[tuple[float, Optional[RGBDFrame]]]:
    """(position, frame) at each position (m along the row) of farm `seed`, the camera moved there by
    the farm's emulated platform; the frame is None where the capture timed out."""
    platform = open_platform(f"emulated://grbl?link=memory&homing=0&seed={seed}&at={positions[0]}")
    with platform:
        yield from frames_at(camera, positions, platform)


def clipped_berry_pixels(frame: RGBDFrame) -> np.ndarray:
    """(clipped, all) counts (2,) int of the ripe berries' pixels in a stereo frame's left IR image:
    clipped at 255, where the imager saturates and the projector's dots are lost; (0, 0) for a frame
    without an IR pair or without ground truth."""
    if frame.ir_right is None or frame.truth is None:
        return np.zeros(2, int)
    berry = frame.truth.labels == RIPE
    return np.array([int((frame.ir[berry] == 255).sum()), int(berry.sum())])


def clipped_share(counts: np.ndarray) -> float:
    """The clipped share of clipped_berry_pixels' (clipped, all) counts; NaN where there are none."""
    return float(counts[0] / counts[1]) if counts[1] else float("nan")
