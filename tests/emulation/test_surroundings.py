"""What glossy surfaces mirror: the cube maps of a camera's daylit surroundings, and what they change in
the emulated D435's IR images."""
from __future__ import annotations

import numpy as np
import pytest
import trimesh

from emulation.d435 import D435Camera
from emulation.materials import GROUND_MAT, MATTE_GREY, RIPE_BERRY, Material
from emulation.scene import Scene, SceneObject
from emulation.stereo import StereoParams, mirrored
from emulation.surroundings import FACES, MAP_SIZE, face_directions, mirror_maps, render_surroundings
from sensors.registry import open_camera
from emulation.world import World, looking_at_row
from sensors.frame import RIPE

HEIGHT = 0.9
# A matte white wall behind the berry, brighter than it, so that the exposure does not clip the berry.
WHITE = Material("white", (0.9, 0.9, 0.9), 0.9, 0.0, 1.0, 0)


def test_each_rendered_texel_holds_the_direction_the_lookup_reads_it_at():
    for rotation in FACES:     # right × down = forward, as every camera frame
        assert np.allclose(np.cross(rotation[:, 0], rotation[:, 1]), rotation[:, 2])
    _, solid = face_directions(MAP_SIZE)
    assert solid.sum() == pytest.approx(4 * np.pi, rel=0.005)

    # A stand-in renderer whose every pixel shows a smooth function of its world direction, for a
    # camera turned every way: the map must read it back at every direction, whatever the face.
    class Seen:
        def __init__(self, k, pose):
            rays = k.rays() @ np.asarray(pose)[:3, :3].T
            self.value = (rays / np.linalg.norm(rays, axis=-1, keepdims=True)) @ np.array([1.0, 2.0, 3.0])
            self.depth = np.ones(self.value.shape, np.float32)

    pose = np.eye(4)
    pose[:3, :3] = trimesh.transformations.rotation_matrix(0.7, (1.0, 2.0, 0.5))[:3, :3]
    maps = render_surroundings(Seen, pose, lambda g, face: g.value, 0.0)[None]
    rng = np.random.default_rng(0)
    for r in rng.standard_normal((500, 3)):
        r /= np.linalg.norm(r)       # in the camera frame; the function is of the world direction
        assert mirrored(maps, 0, *r.astype(np.float32)) == pytest.approx((pose[:3, :3] @ r) @ [1.0, 2.0, 3.0], abs=0.15)


def test_mirror_maps_keep_an_even_sky_and_blur_more_for_duller_surfaces():
    even = np.full((6, MAP_SIZE, MAP_SIZE), 7.0, np.float32)
    assert np.allclose(mirror_maps(even, np.array([10.0, 80.0])), 7.0)
    # Bright above (−y in the camera frame), dark below: straight up and down keep their radiance, and
    # a dull surface's wide lobe mixes more of the other half into a direction near the horizon.
    directions, _ = face_directions(MAP_SIZE)
    split = np.where(directions[..., 1] < 0, 10.0, 0.0).astype(np.float32)
    dull, sharp = mirror_maps(split, np.array([4.0, 80.0]))
    up, down = (np.array(v, np.float32) for v in ((0, -1, 0), (0, 1, 0)))
    near_horizon = np.array((0.0, -0.2, 1.0), np.float32)
    for maps in (dull[None], sharp[None]):
        assert mirrored(maps, 0, *up) > 9.0 and mirrored(maps, 0, *down) < 1.0
    assert mirrored(dull[None], 0, *near_horizon) < mirrored(sharp[None], 0, *near_horizon) - 1.0


def _scene(berry_material):
    """A berry-sized sphere 0.45 m in front of a level camera, a white wall behind it, and a dark floor:
    the sphere's lower half mirrors the floor, its upper half the open sky."""
    ball = trimesh.creation.icosphere(4, 0.02)
    ball.apply_translation((0.0, 0.45, HEIGHT))
    back = trimesh.creation.box((3.0, 0.01, 3.0))
    back.apply_translation((0.0, 1.2, HEIGHT))
    floor = trimesh.creation.box((6.0, 6.0, 0.01))
    return [SceneObject(ball, berry_material, 1), SceneObject(back, WHITE), SceneObject(floor, GROUND_MAT)]


def _ir(objects, sun: float, surroundings: bool):
    cam = D435Camera(World(scene=Scene(objects)), "EMU000042", mount=looking_at_row(height=HEIGHT, tilt_deg=0.0),
                     depth_size=(848, 480), color_size=None, sun=sun,
                     params=StereoParams(surroundings=surroundings))
    with cam:
        frame = cam.capture()
    return frame


def test_in_daylight_a_glossy_berry_mirrors_a_dark_floor_below_and_the_sky_above():
    even, around = _ir(_scene(RIPE_BERRY), 0.3, False), _ir(_scene(RIPE_BERRY), 0.3, True)
    berry = even.truth.labels == RIPE
    assert berry.sum() > 1000
    rows = np.nonzero(berry.any(axis=1))[0]
    y = np.arange(berry.shape[0])[:, None]
    lower = berry & (y > rows.mean() + 0.25 * np.ptp(rows))
    upper = berry & (y < rows.mean() - 0.25 * np.ptp(rows))
    change = lambda part: around.ir[part].mean() - even.ir[part].mean()     # noqa: E731
    assert change(lower) < -10 and abs(change(upper)) < 5, (change(lower), change(upper))
    # The matte wall mirrors nothing: its pixels are the same.
    wall = even.truth.labels == 0
    wall[:, :100] = False
    assert np.mean(around.ir[wall] == even.ir[wall]) > 0.99


def test_the_uri_option_turns_the_surroundings_on_and_off_by_default():
    assert open_camera("emulated://d435?surroundings=1").params.surroundings
    assert not open_camera("emulated://d435").params.surroundings
    with pytest.raises(ValueError, match="surroundings"):
        open_camera("emulated://d435?surroundings=maybe")


def test_without_daylight_or_gloss_there_is_nothing_to_mirror():
    for objects, sun in ((_scene(RIPE_BERRY), 0.0), (_scene(MATTE_GREY), 0.3)):
        assert np.array_equal(_ir(objects, sun, True).ir, _ir(objects, sun, False).ir)
