"""Strawberry plant parts as meshes (metres, world frame): trifoliate leaves on petioles, trusses
(peduncles) arching over the gutter edge, pedicels, flowers, and the berries they carry.

`grow_plant` builds one plant from its own random generator, so a plant is the same whatever else is
in the row. Leaves and stems of a plant are merged into one mesh each (few draw calls); each berry is
its own object, so it gets its own instance id.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import trimesh

from emulation.berry import berry_mesh, calyx_mesh, random_shape
from emulation.materials import RIPE_BERRY, TURNING_BERRY, UNRIPE_BERRY, Material

# Ripeness stages a berry is drawn from, with their probabilities.
STAGES = ((RIPE_BERRY, 0.45), (TURNING_BERRY, 0.2), (UNRIPE_BERRY, 0.35))

LEAFLET_RIM = 22     # rim points of a leaflet (alternate ones are serration teeth)
LEAFLET_RINGS = 3


@dataclass
class Plant:
    """The meshes of one plant. berries: (mesh, material) per fruit, in growth order."""

    leaves: list[trimesh.Trimesh] = field(default_factory=list)
    stems: list[trimesh.Trimesh] = field(default_factory=list)
    flowers: list[trimesh.Trimesh] = field(default_factory=list)
    berries: list[tuple[trimesh.Trimesh, Material]] = field(default_factory=list)


def tube(points: np.ndarray, radius: float, sides: int = 5) -> trimesh.Trimesh:
    """An open tube of `radius` (m) along a polyline `points` (n, 3): stems, petioles, legs."""
    p = np.asarray(points, np.float64)
    tangent = np.gradient(p, axis=0)
    tangent /= np.linalg.norm(tangent, axis=1, keepdims=True)
    helper = np.where(np.abs(tangent[:, 2:3]) < 0.9, [[0.0, 0.0, 1.0]], [[1.0, 0.0, 0.0]])
    u = _cross(tangent, helper)
    u /= np.linalg.norm(u, axis=1, keepdims=True)
    v = _cross(tangent, u)
    phi = np.linspace(0, 2 * np.pi, sides, endpoint=False)
    ring = np.cos(phi)[None, :, None] * u[:, None] + np.sin(phi)[None, :, None] * v[:, None]
    vertices = (p[:, None] + radius * ring).reshape(-1, 3)
    j = np.arange(sides)
    jn = (j + 1) % sides
    faces = []
    for i in range(len(p) - 1):
        a, b = i * sides, (i + 1) * sides
        faces += [np.stack([a + j, a + jn, b + jn], -1), np.stack([a + j, b + jn, b + j], -1)]
    return trimesh.Trimesh(vertices, np.vstack(faces), process=False)


def _cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """a × b over the last axis (np.cross costs ~50 µs a call on these tiny arrays)."""
    a1, a2, a3 = a[..., 0], a[..., 1], a[..., 2]
    b1, b2, b3 = b[..., 0], b[..., 1], b[..., 2]
    return np.stack([a2 * b3 - a3 * b2, a3 * b1 - a1 * b3, a1 * b2 - a2 * b1], axis=-1)


def bezier(p0, p1, p2, p3, samples: int = 8) -> np.ndarray:
    """Points (samples, 3) of a cubic Bézier curve: smooth arching stems from four control points."""
    t = np.linspace(0, 1, samples)[:, None]
    p0, p1, p2, p3 = (np.asarray(p, np.float64) for p in (p0, p1, p2, p3))
    return (1 - t) ** 3 * p0 + 3 * (1 - t) ** 2 * t * p1 + 3 * (1 - t) * t ** 2 * p2 + t ** 3 * p3


def _leaflet_template() -> tuple[np.ndarray, np.ndarray]:
    """Unit leaflet: base at the origin, tip at x = 1, half-width 0.5 at the widest, serrated rim.
    Returns vertices (n, 3) with z = 0 and faces."""
    phi = np.linspace(0, 2 * np.pi, LEAFLET_RIM, endpoint=False)
    teeth = np.where(np.arange(LEAFLET_RIM) % 2 == 0, 1.0, 0.9)
    # Obovate: wider towards the tip, smooth (no teeth) near the base where the leaflet narrows.
    near_base = np.cos(phi) < -0.6
    teeth = np.where(near_base, 0.97, teeth)
    rings = []
    for k in range(1, LEAFLET_RINGS + 1):
        rho = k / LEAFLET_RINGS * (teeth if k == LEAFLET_RINGS else 1.0)
        x = 0.5 + 0.5 * rho * np.cos(phi)
        y = 0.5 * rho * np.sin(phi) * (0.55 + 0.45 * x)       # narrower at the base
        rings.append(np.stack([x, y, np.zeros_like(x)], -1))
    vertices = np.vstack([[[0.5, 0.0, 0.0]], *rings])
    j = np.arange(LEAFLET_RIM)
    jn = (j + 1) % LEAFLET_RIM
    faces = [np.stack([np.zeros_like(j), 1 + j, 1 + jn], -1)]
    for k in range(LEAFLET_RINGS - 1):
        a, b = 1 + k * LEAFLET_RIM, 1 + (k + 1) * LEAFLET_RIM
        faces += [np.stack([a + j, b + j, b + jn], -1), np.stack([a + j, b + jn, a + jn], -1)]
    return vertices, np.vstack(faces)


_LEAFLET_V, _LEAFLET_F = _leaflet_template()


def _frame(forward: np.ndarray, roll: float) -> np.ndarray:
    """Rotation whose x axis is `forward` and whose y axis is rolled by `roll` (rad) about it."""
    x = forward / np.linalg.norm(forward)
    side = np.array([-x[1], x[0], 0.0])                 # z × x
    side = side / np.linalg.norm(side) if np.linalg.norm(side) > 1e-6 else np.array([0.0, 1.0, 0.0])
    up = _cross(x, side)
    y = np.cos(roll) * side + np.sin(roll) * up
    return np.column_stack([x, y, _cross(x, y)])


def leaflet(base: np.ndarray, direction: np.ndarray, length: float, width: float, cup: float,
            droop: float, roll: float) -> trimesh.Trimesh:
    """One leaflet (m): from `base` along `direction`; cup and droop bend it (fractions of its size)."""
    v = _LEAFLET_V.copy()
    v[:, 2] = cup * (2 * v[:, 1]) ** 2 * width - droop * v[:, 0] ** 2 * length
    v[:, 0] *= length
    v[:, 1] *= 2 * width
    return trimesh.Trimesh(v @ _frame(direction, roll).T + base, _LEAFLET_F, process=False)


def trifoliate_leaf(rng: np.random.Generator, crown: np.ndarray, azimuth: float,
                    elevation: float) -> tuple[trimesh.Trimesh, list[trimesh.Trimesh]]:
    """A petiole from `crown` towards `azimuth`/`elevation` (rad) with three leaflets at its tip.
    Returns (petiole, leaflets)."""
    reach = rng.uniform(0.10, 0.20) + (0.05 if elevation < 0.2 else 0.0)   # low leaves clear the edge
    heading = np.array([np.cos(azimuth), np.sin(azimuth), 0.0])
    rise = np.tan(elevation) * reach
    tip = crown + heading * reach + [0.0, 0.0, rise]
    mid = crown + heading * reach * 0.35 + [0.0, 0.0, max(rise, 0.0) * 0.9 + 0.04]
    petiole = tube(bezier(crown, mid, (mid + tip) / 2 + [0, 0, 0.02], tip, 6), 0.0018, 4)
    size = rng.uniform(0.055, 0.085)
    leaflets = []
    for yaw in (0.0, 1.05, -1.05):
        yaw = yaw * rng.uniform(0.85, 1.15) + rng.normal(0, 0.08)
        c, s = np.cos(azimuth + yaw), np.sin(azimuth + yaw)
        pitch = rng.normal(-0.15, 0.25) - 0.3 * (elevation < 0)
        d = np.array([c * np.cos(pitch), s * np.cos(pitch), np.sin(pitch)])
        scale = size * (1.0 if yaw == 0.0 else rng.uniform(0.8, 0.95))
        leaflets.append(leaflet(tip, d, scale, scale * 0.38, cup=rng.uniform(0.05, 0.2),
                                droop=rng.uniform(0.05, 0.25), roll=rng.normal(0, 0.25)))
    return petiole, leaflets


def flower_mesh(centre: np.ndarray, facing: np.ndarray, rng: np.random.Generator,
                petals: int = 5) -> trimesh.Trimesh:
    """A flat five-petalled flower (~25 mm across) at `centre` facing `facing`."""
    radius = rng.uniform(0.010, 0.014)
    phi = np.linspace(0, 2 * np.pi, 4 * petals, endpoint=False) + rng.uniform(0, np.pi)
    lobes = radius * (0.55 + 0.45 * np.abs(np.cos(phi * petals / 2)))
    rim = np.stack([np.zeros_like(phi), lobes * np.cos(phi), lobes * np.sin(phi)], -1)
    rim[:, 0] = -0.15 * lobes                                   # petals slightly cupped
    vertices = np.vstack([[[0.002, 0.0, 0.0]], rim]) @ _frame(facing, 0.0).T + centre
    k = np.arange(len(phi))
    faces = np.stack([np.zeros_like(k), 1 + k, 1 + (k + 1) % len(phi)], -1)
    return trimesh.Trimesh(vertices, faces, process=False)


def hang_pose(rng: np.random.Generator) -> tuple[np.ndarray, float]:
    """How a berry hangs from its pedicel: (tilt (2,) rad about x and y, about 14° sd each; spin rad)."""
    tilt = rng.normal(0.0, 0.25, 2)
    return tilt, float(rng.uniform(0, 2 * np.pi))


def hang(mesh: trimesh.Trimesh, at: np.ndarray, tilt: np.ndarray, spin: float) -> trimesh.Trimesh:
    """Place a berry-frame mesh (calyx at origin, tip along -z) at `at` (m, world frame), its axis
    tilted by the small vector `tilt` (rad about x and y) and spun by `spin` (rad) about its axis."""
    rot = trimesh.transformations.euler_matrix(tilt[0], tilt[1], spin, "sxyz")[:3, :3]
    return trimesh.Trimesh(mesh.vertices @ rot.T + at, mesh.faces, process=False)


def truss(rng: np.random.Generator, crown: np.ndarray, edge_y: float, edge_z: float, plant: Plant,
          outward: float = -1.0) -> None:
    """A truss from `crown` over a gutter edge (y = edge_y, top z = edge_z) hanging into the aisle on
    the `outward` side (-1: towards -y, +1: towards +y), ending in a cluster of berries (and sometimes
    a flower); appended to `plant`."""
    o = outward
    dx = rng.normal(0.0, 0.06)
    drop = rng.uniform(0.08, 0.26)
    over = np.array([crown[0] + dx * 0.6, edge_y + o * 0.005, edge_z + 0.012])
    end = np.array([crown[0] + dx, edge_y + o * rng.uniform(0.02, 0.06), edge_z - drop])
    path = np.vstack([bezier(crown, crown + [dx * 0.2, o * 0.03, 0.04], over + [0, -o * 0.03, 0.015], over, 6),
                      bezier(over, over + [dx * 0.1, o * 0.02, 0.0], end + [0, 0, 0.06], end, 7)[1:]])
    plant.stems.append(tube(path, 0.0022, 5))
    for _ in range(int(rng.integers(1, 6))):
        material = STAGES[rng.choice(len(STAGES), p=[p for _, p in STAGES])][0]
        shape = random_shape(rng)
        a = rng.uniform(0, 2 * np.pi)
        reach = rng.uniform(0.015, 0.045)
        calyx = end + [reach * np.cos(a), reach * np.sin(a) * 0.6, -rng.uniform(0.01, 0.04)]
        calyx[1] = edge_y + o * max(o * (calyx[1] - edge_y), 0.025)   # fruit hangs clear of the gutter wall
        plant.stems.append(tube(bezier(end, end + [0, 0, -0.005], calyx + [0, 0, 0.012], calyx, 5),
                                0.0012, 4))
        tilt, spin = hang_pose(rng)
        plant.berries.append((hang(berry_mesh(shape), calyx, tilt, spin), material))
        plant.stems.append(hang(calyx_mesh(shape.length * shape.width_ratio / 2, rng), calyx, tilt, spin))
    if rng.random() < 0.35:
        a = rng.uniform(0, 2 * np.pi)
        head = end + [0.03 * np.cos(a), o * 0.01, rng.uniform(-0.02, 0.01)]
        plant.stems.append(tube(np.vstack([end, head]), 0.0010, 4))
        facing = np.array([rng.normal(0, 0.4), o, rng.normal(-0.3, 0.3)])
        plant.flowers.append(flower_mesh(head, facing, rng))


def grow_plant(rng: np.random.Generator, crown: np.ndarray, edge_y: float, far_edge_y: float,
               edge_z: float) -> Plant:
    """One plant whose crown sits at `crown` on a grow bag; the gutter's aisle-side edge is at
    y = edge_y, its far edge at far_edge_y, its top at z = edge_z. Leaves spread all round, more of
    them over the aisle; most trusses hang over the aisle side, some over the far side."""
    plant = Plant()
    for _ in range(int(rng.integers(5, 10))):
        towards_aisle = rng.random() < 0.45
        if towards_aisle:
            azimuth = -np.pi / 2 + rng.normal(0, 0.5)
            elevation = rng.uniform(-0.35, 0.35)
        else:
            azimuth = rng.uniform(0, 2 * np.pi)
            elevation = rng.uniform(0.35, 1.0)
        petiole, leaflets = trifoliate_leaf(rng, crown, azimuth, elevation)
        plant.stems.append(petiole)
        plant.leaves.extend(leaflets)
    for _ in range(int(rng.integers(1, 4))):
        if rng.random() < 0.75:
            truss(rng, crown, edge_y, edge_z, plant, outward=-1.0)
        else:
            truss(rng, crown, far_edge_y, edge_z, plant, outward=1.0)
    return plant
