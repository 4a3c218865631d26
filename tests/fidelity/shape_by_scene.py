"""How much of each sensor's berry flattening the scene decides: the shape indicators of the same ripe
berries from simple scenes to the farm, relative to the paper's simulated sensor without reflectance
(emulated://paper?reflectance=0), as `berrysense evaluate-shape` measures them.

    bash .ci/env python -m tests.fidelity.shape_by_scene [--distance 0.45] [--groups 3] [--seed 3] [--stops 8]
        [--wall 0.15] [--white-ground]

Scenes, each a row of berries at --distance m in front of the camera (level, looking straight at them)
with a leaf-covered wall --wall m behind (and with --white-ground the farm's white aisle ground cover
0.35 m below the camera from 0.3 to 1.5 m ahead, in the lower part of the D435's view: the wall must
then stand 0.63 m or more ahead, or it hides the cover):
- smooth: the farm's berry profiles without their irregularity (solids of revolution), hanging plumb;
- irregular: the same berries with the farm's lobes, flat sides, shoulders and achene pits, plumb;
- hung: those irregular berries tilted and spun as the farm's plants hang them;
- farm: the procedural farm of --seed, --stops stops 0.4 m apart from 1.0 m.
Prints a Markdown table: berries measured by both, and mean roundness and mean smallest normalised
radius over the simulated sensor's on the same berries (×R / ×r₁); the noise-free column over the
noise-free simulated sensor's, so it shows ΔP alone. The stereo columns also give the share of the
berries' pixels that the left IR image clips (255): the auto exposure follows the scene, and where
the berries are the brightest thing in view they saturate and lose the dots. Run on demand; not part of
the test suite.
"""
from __future__ import annotations

import argparse
import dataclasses
from typing import Callable

import numpy as np
import trimesh

from emulation.berry import Irregularity, berry_mesh, random_shape
from emulation.d435 import D435Camera
from emulation.dcam710 import DCAM710Camera
from emulation.materials import GROUND_COVER, LEAF_MAT, RIPE_BERRY
from emulation.paper import PaperCamera, PaperParams
from emulation.plant import hang, hang_pose
from emulation.scene import Scene, SceneObject
from emulation.world import World, looking_at_row, shared_world
from tests.fidelity import clipped_berry_pixels, clipped_share
from tests.fidelity.ablate_d435 import frame_shapes, measure, ratios

BERRIES = 7                     # per group, 6 cm apart across the view
# m ahead of the camera from which the ground cover, 0.35 m below, shows below the wall: the D435's
# lowest row looks 29° down at 848x480, so it meets the cover 0.63 m ahead (the D435's exposure is what
# the cover changes).
GROUND_IN_VIEW = 0.63
LEVEL = looking_at_row(tilt_deg=0.0)


def _paper(reflectance: bool, sigma: float = PaperParams.sigma) -> Callable[..., PaperCamera]:
    return lambda world, mount, seed: PaperCamera(world, PaperParams(reflectance=reflectance, sigma=sigma),
                                                  mount=mount, seed=seed)


# The simulated sensor without reflectance, with its noise and without, that the sensors are compared with.
REFERENCES = {"noisy": _paper(False), "noise-free": _paper(False, sigma=0.0)}
# Each column: its camera (world, mount, seed) and the reference it is compared with.
CAMERAS = {
    "paper, reflectance": (_paper(True), "noisy"),
    "paper, reflectance, noise 0 on both": (_paper(True, sigma=0.0), "noise-free"),
    "DCAM710": (lambda world, mount, seed: DCAM710Camera(world, f"EMU{seed:06d}", color_size=None, mount=mount,
                                                         seed=seed), "noisy"),
    "D435": (lambda world, mount, seed: D435Camera(world, f"EMU{seed:06d}", color_size=None, mount=mount, seed=seed),
             "noisy"),
    "D435, projector off": (lambda world, mount, seed: D435Camera(world, f"EMU{seed:06d}", color_size=None,
                                                                  mount=mount, seed=seed, emitter=False), "noisy"),
}


def berry_row(distance: float, rng: np.random.Generator, smooth: bool, hung: bool, wall_behind: float = 0.15,
              ground: bool = False) -> World:
    """BERRIES ripe berries in a row at `distance` m in front of a level camera at the origin of the
    row, calyx up, before a leaf wall `wall_behind` m behind them; ground: white ground cover below."""
    height = LEVEL.translation[2]
    objects = []
    for i in range(BERRIES):
        shape = random_shape(rng)
        if smooth:
            shape = dataclasses.replace(shape, irregularity=Irregularity())
        calyx = np.array([0.06 * (i - (BERRIES - 1) / 2), distance, height + shape.length / 2])
        tilt, spin = hang_pose(rng) if hung else (np.zeros(2), 0.0)
        objects.append(SceneObject(hang(berry_mesh(shape), calyx, tilt, spin), RIPE_BERRY, i + 1))
    wall = trimesh.creation.box((2.0, 0.01, 1.5))
    wall.apply_translation((0.0, distance + wall_behind, height))
    objects.append(SceneObject(wall, LEAF_MAT))
    if ground:
        cover = trimesh.creation.box((3.0, 1.2, 0.01))
        cover.apply_translation((0.0, 0.9, height - 0.35))
        objects.append(SceneObject(cover, GROUND_COVER))
    return World(scene=Scene(objects))


def shapes_of(camera) -> tuple[dict, np.ndarray]:
    """frame_shapes of the camera's first frame, and its clipped_berry_pixels."""
    with camera:
        frame = camera.capture()
    return frame_shapes(frame), clipped_berry_pixels(frame)


def cell(shapes: dict, reference: dict, clipped: np.ndarray) -> str:
    n, r, r1 = ratios(shapes, reference)
    text = f"{n}, ×{r:.2f} / ×{r1:.2f}" if n else "—"
    return text + (f", {clipped_share(clipped):.2f} clipped" if clipped[1] else "")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--distance", type=float, default=0.45)
    parser.add_argument("--groups", type=int, default=3, help="rows of berries per simple scene")
    parser.add_argument("--seed", type=int, default=3)
    parser.add_argument("--stops", type=int, default=8, help="farm stops (0: no farm row)")
    parser.add_argument("--wall", type=float, default=0.15, help="m from the berries to the leaf wall behind")
    parser.add_argument("--white-ground", action="store_true",
                        help="white ground cover below the simple scenes' berries, as the farm's aisle "
                             "(needs --distance + --wall of 0.63 m or more)")
    args = parser.parse_args()
    if not args.wall > 0:
        raise SystemExit(f"--wall {args.wall}: give the leaf wall's distance behind the berries, > 0 m")
    if args.white_ground and args.distance + args.wall < GROUND_IN_VIEW:
        raise SystemExit(f"--white-ground: the leaf wall {args.distance + args.wall:.2f} m ahead hides the ground "
                         f"cover; give --wall so that it stands {GROUND_IN_VIEW} m or more ahead")
    print(f"berries {args.distance} m from the camera (simple scenes, {args.groups}×{BERRIES} berries, a leaf "
          f"wall {args.wall} m behind{', white ground cover below' if args.white_ground else ''}); "
          f"farm seed {args.seed}, {args.stops} stops\n")
    print("| scene | " + " | ".join(CAMERAS) + " |")
    print("|---|" + "---|" * len(CAMERAS))
    for scene, smooth, hung in (("smooth, plumb", True, False), ("irregular, plumb", False, False),
                                ("irregular, hung as on the farm", False, True)):
        found = {name: {} for name in (*REFERENCES, *CAMERAS)}
        clipped = {name: np.zeros(2, int) for name in found}
        for group in range(args.groups):
            world = berry_row(args.distance, np.random.default_rng(group), smooth, hung, args.wall, args.white_ground)
            makers = {**REFERENCES, **{name: make for name, (make, _) in CAMERAS.items()}}
            for name, make in makers.items():
                shapes, counts = shapes_of(make(world, LEVEL, 0))
                found[name].update({(group, k): v for k, v in shapes.items()})
                clipped[name] += counts
        print(f"| {scene} | " + " | ".join(cell(found[n], found[ref], clipped[n]) for n, (_, ref) in CAMERAS.items())
              + " |", flush=True)
    if args.stops < 1:
        return
    world = shared_world(args.seed)
    positions = [1.0 + 0.4 * i for i in range(args.stops)]
    references = {name: measure(make(world, None, args.seed), positions, args.seed)[0]
                  for name, make in REFERENCES.items()}
    cells = []
    for make, ref in CAMERAS.values():
        shapes, clipped = measure(make(world, None, args.seed), positions, args.seed)
        cells.append(cell(shapes, references[ref], clipped))
    print(f"| farm (seed {args.seed}) | " + " | ".join(cells) + " |")


if __name__ == "__main__":
    main()
