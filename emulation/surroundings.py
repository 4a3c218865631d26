"""What a glossy surface mirrors in daylight: the daylit surroundings of a camera, as cube maps.

A wet berry is a small convex mirror. In daylight it mirrors what lies around it: the open sky, the
aisle's white ground cover, the black plastic under the table, the table and the leaves. Each
imager sees that mirrored image from its own place, so it moves over the fruit between the two views
as no surface texture does: the mirrored picture lies behind the skin (for a sphere of radius r, half
way to its centre, where a convex mirror's images of distant things lie), not on it. A stereo matcher
that matches it measures that picture, not the surface.

`render_surroundings` renders the six faces of a cube around a camera, each texel the daylight
radiance of what is seen there (the diffuse daylight of `emulation.stereo.surface_radiance`, and the
even sky where nothing is hit), in the camera's orientation, so that both imagers of a pair use one
map. `mirror_maps` blurs it by each glossy material's lobe: a Phong lobe cos^(s/4) about the mirror
direction for the Blinn-Phong exponent s, normalised, so that an even surrounding of radiance L gives
back L (the even sky of the surface_radiance model without surroundings). The kernel that reads the
maps is `emulation.stereo.mirrored`.

Modelling choices, said so: the cube sits at the left imager, so the surroundings behind the fruit
(seen only at its rim) are seen from the camera's place; the surfaces of the map are lit by daylight
alone (no projector light) and mirror the even sky, not the map; the polytunnel's wall reflects
daylight as a matte sheet rather than letting the sky's light through; wherever nothing is rendered
(above the farm, which has no roof, beyond the aisle's floor and beyond the rendered stretch of row,
emulation.world's VIEW_RADIUS) the sky is even.
"""
from __future__ import annotations

import numba
import numpy as np

from sensors.geometry import Intrinsics

# The cube's faces in the camera's optical frame (x right, y down, z forward): each the rotation whose
# columns are the face camera's right, down and forward axes.
FACES = np.array([
    [[0, 0, 1], [0, 1, 0], [-1, 0, 0]],     # +x: forward = right of the camera
    [[0, 0, -1], [0, 1, 0], [1, 0, 0]],     # −x
    [[1, 0, 0], [0, 0, -1], [0, 1, 0]],     # −y: up
    [[1, 0, 0], [0, 0, 1], [0, -1, 0]],     # +y: down
    [[1, 0, 0], [0, 1, 0], [0, 0, 1]],      # +z: the camera's own view
    [[-1, 0, 0], [0, 1, 0], [0, 0, -1]],    # −z: behind the camera
], np.float64)
RENDER_SIZE = 32        # px: each face as rendered (2.8° texels) ...
MAP_SIZE = 16           # ... and as the mirror maps hold it (5.6°): the glossy lobes are wider


def face_intrinsics(size: int) -> Intrinsics:
    """A 90° square view of `size` px, one cube face."""
    return Intrinsics(size, size, size / 2.0, size / 2.0, (size - 1) / 2.0, (size - 1) / 2.0)


def face_directions(size: int) -> tuple[np.ndarray, np.ndarray]:
    """Unit directions (6, S, S, 3) of every face texel's centre in the camera frame, and the solid
    angle (6, S, S) of each texel (sr; they sum to 4π)."""
    rays = face_intrinsics(size).rays().astype(np.float64)            # z = 1
    solid = (2.0 / size) ** 2 / np.linalg.norm(rays, axis=-1) ** 3
    unit = rays / np.linalg.norm(rays, axis=-1, keepdims=True)
    return np.einsum("fij,hwj->fhwi", FACES, unit), np.broadcast_to(solid, (6, size, size)).copy()


def render_surroundings(render, pose: np.ndarray, radiance, sky_radiance: float,
                        size: int = RENDER_SIZE) -> np.ndarray:
    """Daylight radiance (6, MAP_SIZE, MAP_SIZE) float32 around a camera at `pose` (4x4 camera-to-world),
    in the camera's orientation (FACES), each texel the mean of the size/MAP_SIZE squared rendered ones.

    render(intrinsics, pose) -> GBuffer renders a view (emulation.world.World.render, geometry pass);
    radiance(gbuffer, face_pose) -> (S, S) the daylight radiance of the surfaces it holds;
    sky_radiance: the radiance where nothing is hit (the even sky, the module's relative units)."""
    if size % MAP_SIZE:
        raise ValueError(f"size={size} px must be a multiple of MAP_SIZE ({MAP_SIZE})")
    k = face_intrinsics(size)
    faces = np.empty((6, size, size), np.float32)
    for i, rotation in enumerate(FACES):
        face_pose = np.array(pose, np.float64)
        face_pose[:3, :3] = face_pose[:3, :3] @ rotation
        g = render(k, face_pose)
        faces[i] = np.where(g.depth > 0, radiance(g, face_pose), np.float32(sky_radiance))
    step = size // MAP_SIZE
    return faces.reshape(6, MAP_SIZE, step, MAP_SIZE, step).mean(axis=(2, 4)).astype(np.float32)


def mirror_maps(surroundings: np.ndarray, shininess: np.ndarray) -> np.ndarray:
    """The surroundings (6, S, S) blurred by the mirror lobe of each Blinn-Phong exponent in
    `shininess` (M,): (M, 6, S, S) float32, each texel the lobe-weighted mean radiance about its
    direction, the lobe cos^(s/4) of the angle (Blinn-Phong's width about the mirror direction)."""
    size = surroundings.shape[1]
    directions, solid = face_directions(size)
    d = directions.reshape(-1, 3).astype(np.float32)
    out = _prefilter(d, solid.reshape(-1).astype(np.float32), surroundings.reshape(-1).astype(np.float32),
                     np.asarray(shininess, np.float32) / np.float32(4))
    return out.reshape(len(shininess), 6, size, size)


@numba.njit(parallel=True, cache=True, fastmath=True)
def _prefilter(directions, solid, radiance, exponents):
    n, m = directions.shape[0], exponents.shape[0]
    out = np.empty((m, n), np.float32)
    for i in numba.prange(n):
        total = np.zeros(m, np.float32)
        weight = np.zeros(m, np.float32)
        for j in range(n):
            c = (directions[i, 0] * directions[j, 0] + directions[i, 1] * directions[j, 1]
                 + directions[i, 2] * directions[j, 2])
            if c <= 0:
                continue
            log_c = np.log(c)
            for e in range(m):
                w = solid[j] * np.exp(exponents[e] * log_c)
                total[e] += w * radiance[j]
                weight[e] += w
        for e in range(m):
            out[e, i] = total[e] / weight[e]
    return out
