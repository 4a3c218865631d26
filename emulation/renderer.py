"""Headless pyrender G-buffer renderer: colour, metric depth, labels, instances, normals, NIR and gloss.

One `render` call per view. Passes: "geometry" (a flat pass drawing each object in its own id colour,
giving depth and per-pixel object ids, from which labels, instances, NIR reflectance and gloss are
looked up, plus a flat pass giving interpolated vertex normals) and "color" (a lit pass). EGL is tried
first, OSMesa second (`PYOPENGL_PLATFORM` overrides); a process holds one GL context, since pyrender's
mesh buffers belong to the context that uploaded them.

Objects are drawn in batches: those whose centres fall in the same CHUNK of row are merged into one
mesh per pass (one per material for the lit pass), because pyrender's per-draw cost in Python, not the
triangles, dominates a view of a few hundred small plant parts. A batch is rebuilt only when its set
of objects changes, so a camera moving along the row re-merges only the chunks at the view's edges.
"""
from __future__ import annotations

import os
import threading
from dataclasses import dataclass
from typing import Optional, Sequence

import numba
import numpy as np
import trimesh

from sensors.errors import BackendUnavailable
from sensors.geometry import Intrinsics
from emulation.materials import Material
from emulation.scene import SceneObject
from emulation.sun import SUN, TO_SUN, diffuse_share

# Optical frame (x right, y down, z forward) to OpenGL camera frame (x right, y up, z backward).
OPTICAL_TO_GL = np.diag([1.0, -1.0, -1.0, 1.0])
Z_NEAR, Z_FAR = 0.02, 20.0


@dataclass(frozen=True, eq=False)
class GBuffer:
    """Per-pixel render of one view, all (H, W) unless noted.

    depth: float32 metres along the optical axis, 0 where nothing was hit. labels: uint8 class ids.
    instances: uint16. normals: (H, W, 3) float32 unit normals in the camera frame, facing the camera.
    nir: float32 NIR reflectance. gloss: float32 specular fraction. shininess: float32 Phong exponent.
    material: uint16 index into materials (0 where nothing was hit), the surface's Material.
    color: (H, W, 3) uint8 lit RGB, or None if not rendered. intrinsics, pose (4x4 camera-to-world,
    optical frame) describe the view.
    """

    intrinsics: Intrinsics
    pose: np.ndarray
    depth: np.ndarray
    labels: np.ndarray
    instances: np.ndarray
    normals: np.ndarray
    nir: np.ndarray
    gloss: np.ndarray
    shininess: np.ndarray
    material: Optional[np.ndarray] = None
    materials: tuple = ()
    color: Optional[np.ndarray] = None

    @property
    def hit(self) -> np.ndarray:
        return self.depth > 0

    def points(self) -> np.ndarray:
        """(H, W, 3) float32 points in the camera frame (metres); 0 where nothing was hit."""
        return self.intrinsics.rays() * self.depth[..., None]


def _single_sample_framebuffers() -> None:
    """Make pyrender's offscreen framebuffer single-sampled. pyrender draws into a 4x multisampled
    buffer and resolves it on every read; on a software GL (llvmpipe) that resolve and the 4x
    fragment work cost more than the drawing itself, and one sample per pixel keeps depth, object
    ids and normals exact per pixel."""
    import pyrender.renderer as gl_renderer
    if getattr(gl_renderer, "_single_sample", False):
        return
    storage = gl_renderer.glRenderbufferStorageMultisample
    gl_renderer.glRenderbufferStorageMultisample = \
        lambda target, samples, fmt, width, height: storage(target, 0, fmt, width, height)
    gl_renderer._single_sample = True


def _platforms() -> list[str]:
    forced = os.environ.get("PYOPENGL_PLATFORM")
    return [forced] if forced else ["egl", "osmesa"]


class Renderer:
    """Renders lists of SceneObjects. Keeps meshes uploaded between calls, so a camera moving along the
    row only uploads what comes into view."""

    def __init__(self) -> None:
        self._gl = None
        self._scene = None
        self._batches: dict[int, _Batch] = {}       # chunk index -> its merged meshes in the scene
        self._parts: dict[SceneObject, _Part] = {}  # objects' render-ready arrays and id colours
        self._uid = 0
        # Per uid: label, instance, NIR, gloss, shininess, material index; row 0 is "nothing hit".
        self._props = np.zeros((1024, 6), np.float32)
        self._materials: dict[Material, int] = {}                 # material -> index (from 1)
        self._lock = threading.Lock()               # one view at a time: cameras may capture from threads
        self.platform: Optional[str] = None

    def _context(self, width: int, height: int):
        if self._gl is None:
            errors = []
            for platform in _platforms():
                os.environ["PYOPENGL_PLATFORM"] = platform
                try:
                    import pyrender
                    _single_sample_framebuffers()
                    self._gl = pyrender.OffscreenRenderer(width, height)
                    self.platform = platform
                    break
                except Exception as e:  # noqa: BLE001 - each platform's failure is reported together
                    errors.append(f"{platform}: {type(e).__name__}: {e}")
                    if "pyrender" in str(e) and isinstance(e, ImportError):
                        break
            if self._gl is None:
                raise BackendUnavailable(
                    "no headless OpenGL for the emulators (" + "; ".join(errors) + "). Install the system "
                    "packages: apt-get install libegl1 libgl1 libosmesa6, and the Python packages "
                    "pyrender and PyOpenGL>=3.1.5 (pip install -e .)")
            import pyrender
            self._scene = pyrender.Scene(bg_color=(0.62, 0.74, 0.88, 1.0))
            self._camera = pyrender.IntrinsicsCamera(1, 1, 0, 0, znear=Z_NEAR, zfar=Z_FAR)
            self._camera_node = self._scene.add(self._camera, pose=np.eye(4))
        self._gl.viewport_width, self._gl.viewport_height = width, height
        return self._gl

    def _sync(self, objects: Sequence[SceneObject]) -> None:
        groups: dict[int, list[SceneObject]] = {}
        for obj in dict.fromkeys(objects):                       # drop repeats, keep order
            groups.setdefault(_chunk_of(obj), []).append(obj)
        for key in [k for k in self._batches if k not in groups]:
            self._drop(key)
        for key, members in groups.items():
            batch = self._batches.get(key)
            if batch is None or batch.members != tuple(members):
                if batch is not None:
                    self._drop(key)
                self._batches[key] = self._upload(tuple(members))
        if len(self._parts) > 4 * max(len(objects), 256):         # forget parts long out of view
            live = set(objects)
            self._parts = {o: p for o, p in self._parts.items() if o in live}

    def _drop(self, key: int) -> None:
        for node in self._batches.pop(key).nodes:
            self._scene.remove_node(node)

    def _part(self, obj: SceneObject) -> "_Part":
        """An object's render-ready arrays, made once per object."""
        part = self._parts.get(obj)
        if part is None:
            # Split vertices at creases so boxes and leaf edges keep their face normals.
            mesh = trimesh.graph.smooth_shade(obj.mesh, angle=np.radians(35))
            part = _Part(np.asarray(mesh.vertices, np.float32), np.asarray(mesh.faces, np.uint32),
                         np.asarray(mesh.vertex_normals, np.float32), self._next_uid())
            self._parts[obj] = part
            if part.uid >= len(self._props):
                grown = np.zeros((max(2 * len(self._props), part.uid + 1), self._props.shape[1]), np.float32)
                grown[:len(self._props)] = self._props
                self._props = grown
            m = obj.material
            index = self._materials.setdefault(m, len(self._materials) + 1)
            self._props[part.uid] = (m.label, obj.instance, m.nir, m.gloss, m.shininess, index)
        return part

    def _upload(self, members: tuple) -> "_Batch":
        import pyrender
        parts = [self._part(o) for o in members]
        white = pyrender.MetallicRoughnessMaterial(baseColorFactor=(1.0, 1.0, 1.0, 1.0), doubleSided=True)
        shaded = [shade(o.material, p.normals) for o, p in zip(members, parts)]
        normal_colours = [np.hstack([p.normals * 0.5 + 0.5, np.ones((len(p.normals), 1))]) for p in parts]
        id_colours = [np.tile([(p.uid & 255) / 255, ((p.uid >> 8) & 255) / 255, ((p.uid >> 16) & 255) / 255,
                               1.0], (len(p.vertices), 1)) for p in parts]
        meshes = tuple(pyrender.Mesh([_primitive(parts, material=white, colours=c)])
                       for c in (shaded, normal_colours, id_colours))
        return _Batch(members, meshes, tuple(self._scene.add(m) for m in meshes))

    def _next_uid(self) -> int:
        """A 24-bit id no known object holds (the flat colour the id pass draws it in)."""
        taken = {p.uid for p in self._parts.values()}
        while True:
            self._uid = self._uid % 0xFFFFFF + 1
            if self._uid not in taken:
                return self._uid

    def render(self, objects: Sequence[SceneObject], intrinsics: Intrinsics, pose: np.ndarray,
               color: bool = True, geometry: bool = True) -> GBuffer:
        """Render `objects` seen by a camera with `intrinsics` at `pose` (4x4 camera-to-world, optical).

        color: run the lit pass; geometry: run the id and normal passes (else labels, normals, … are
        zero and depth comes from the lit pass). Neither: one depth-only pass (e.g. a shadow map).
        """
        with self._lock:
            if self.platform == "egl":
                # The client API is per-thread EGL state: bind desktop GL in whichever thread draws.
                from OpenGL.EGL import EGL_OPENGL_API, eglBindAPI
                eglBindAPI(EGL_OPENGL_API)
            try:
                return self._render(objects, intrinsics, pose, color, geometry)
            finally:
                self._release()

    def _release(self) -> None:
        """Release the GL context from this thread (pyrender leaves an EGL context current), so that
        a camera capturing from another thread can draw the next view."""
        if self.platform == "egl" and self._gl is not None:
            from OpenGL.EGL import EGL_NO_CONTEXT, EGL_NO_SURFACE, eglMakeCurrent
            eglMakeCurrent(self._gl._platform._egl_display, EGL_NO_SURFACE, EGL_NO_SURFACE, EGL_NO_CONTEXT)

    def _render(self, objects: Sequence[SceneObject], intrinsics: Intrinsics, pose: np.ndarray,
                color: bool, geometry: bool) -> GBuffer:
        import pyrender
        k = intrinsics
        gl = self._context(k.width, k.height)
        self._sync(objects)
        # pyrender puts pixel centres at half-integers, Intrinsics at integers: shift by half a pixel.
        self._camera.fx, self._camera.fy = k.fx, k.fy
        self._camera.cx, self._camera.cy = k.cx + 0.5, k.cy + 0.5
        self._scene.set_pose(self._camera_node, np.asarray(pose, np.float64) @ OPTICAL_TO_GL)
        h, w = k.height, k.width
        batches = list(self._batches.values())
        rgb = depth = None
        if color:
            self._show(batches, LIT)
            rgb, depth = gl.render(self._scene, flags=pyrender.RenderFlags.FLAT)
            rgb = np.ascontiguousarray(rgb[..., :3])
        elif not geometry:
            # pyrender's DEPTH_ONLY pass culls back faces; the flat id pass keeps them and is as cheap.
            self._show(batches, IDS)
            _, depth = gl.render(self._scene, flags=pyrender.RenderFlags.FLAT)
            self._show(batches, LIT)
        if geometry:
            # Ids come from a flat pass rather than pyrender's SEG pass, which culls back faces and so
            # loses leaves and petals seen from below.
            self._show(batches, IDS)
            ids_rgb, depth = gl.render(self._scene, flags=pyrender.RenderFlags.FLAT)
            self._show(batches, NORMALS)
            encoded, _ = gl.render(self._scene, flags=pyrender.RenderFlags.FLAT)
            self._show(batches, LIT)
            labels, instances, material, nir, gloss, shin, normals = _decode_geometry(
                ids_rgb, encoded, depth, self._props, np.ascontiguousarray(np.asarray(pose, np.float64)[:3, :3]),
                intrinsics.rays())
        else:
            labels, instances, material = (np.zeros((h, w), t) for t in (np.uint8, np.uint16, np.uint16))
            nir, gloss, shin = (np.zeros((h, w), np.float32) for _ in range(3))
            normals = np.zeros((h, w, 3), np.float32)
        return GBuffer(intrinsics=k, pose=np.asarray(pose, np.float64), depth=depth.astype(np.float32),
                       labels=labels, instances=instances, normals=normals, nir=nir, gloss=gloss,
                       shininess=shin, material=material, materials=(None, *self._materials), color=rgb)

    @staticmethod
    def _show(batches, which: int) -> None:
        """Make one of each batch's meshes (LIT, NORMALS or IDS) visible."""
        for b in batches:
            for i, mesh in enumerate(b.meshes):
                mesh.is_visible = i == which


@numba.njit(parallel=True, cache=True)
def _decode_geometry(ids_rgb, encoded, depth, props, rot, rays):
    """The id and normal passes per pixel in one pass: each object's properties (label, instance, NIR,
    gloss, shininess, material index: the rows of `props`) looked up by the 24-bit id its flat colour
    encodes (0 where nothing or the sky was hit), and the world normal encoded as (n + 1)·127.5 turned
    into the camera frame (Rᵀn) as a unit vector facing the camera (0 where nothing was hit).

    ids_rgb, encoded: (H, W, 3+) uint8 pass images; depth (H, W) float32 m; props (N, 6) float32;
    rot: the camera-to-world rotation (3, 3) float64; rays (H, W, 3) float32 of the view."""
    h, w = depth.shape
    labels = np.empty((h, w), np.uint8)
    instances = np.empty((h, w), np.uint16)
    material = np.empty((h, w), np.uint16)
    nir, gloss, shin = np.empty((h, w), np.float32), np.empty((h, w), np.float32), np.empty((h, w), np.float32)
    normals = np.empty((h, w, 3), np.float32)
    r = (rot / 127.5).astype(np.float32)
    offset = np.empty(3, np.float32)
    for j in range(3):
        offset[j] = rot[0, j] + rot[1, j] + rot[2, j]
    for y in numba.prange(h):
        for x in range(w):
            hit = depth[y, x] > 0
            i = np.int32(ids_rgb[y, x, 0]) | (np.int32(ids_rgb[y, x, 1]) << 8) | (np.int32(ids_rgb[y, x, 2]) << 16)
            if not hit or i >= props.shape[0]:
                i = 0                                  # the sky colour is no object's id
            labels[y, x], instances[y, x] = np.uint8(props[i, 0]), np.uint16(props[i, 1])
            nir[y, x], gloss[y, x], shin[y, x] = props[i, 2], props[i, 3], props[i, 4]
            material[y, x] = np.uint16(props[i, 5])
            e0, e1, e2 = np.float32(encoded[y, x, 0]), np.float32(encoded[y, x, 1]), np.float32(encoded[y, x, 2])
            n0 = e0 * r[0, 0] + e1 * r[1, 0] + e2 * r[2, 0] - offset[0]
            n1 = e0 * r[0, 1] + e1 * r[1, 1] + e2 * r[2, 1] - offset[1]
            n2 = e0 * r[0, 2] + e1 * r[1, 2] + e2 * r[2, 2] - offset[2]
            length = np.sqrt(n0 * n0 + n1 * n1 + n2 * n2)
            scale = np.float32(0)
            if hit and length > 0.1:
                scale = np.float32(1) / length
                if n0 * rays[y, x, 0] + n1 * rays[y, x, 1] + n2 * rays[y, x, 2] > 0:
                    scale = -scale                     # face the camera
            normals[y, x, 0], normals[y, x, 1], normals[y, x, 2] = n0 * scale, n1 * scale, n2 * scale
    return labels, instances, material, nir, gloss, shin, normals


LIT, NORMALS, IDS = range(3)    # the meshes of a batch, one per kind of pass
# The colour pass is lit by the default day (emulation.sun), whatever a camera's sun=, as it is baked
# once per object: its share of sky light, the rest from the sun by each surface's facing; EXPOSURE is
# the linear level of a white surface, averaged over facings.
SKY, EXPOSURE = diffuse_share(SUN), 0.725
CHUNK = 0.5                     # m of row merged into one batch


def _chunk_of(obj: SceneObject) -> int:
    lo, hi = obj.x_range
    return int(np.floor((lo + hi) / 2 / CHUNK))


def shade(material: Material, normals: np.ndarray) -> np.ndarray:
    """Per-vertex RGBA (n, 4) of a surface under the default day's sky and sun, baked once per object.

    The colour pass draws these flat: on a software GL, pyrender's physically based shader costs
    several times a flat pass, and the colour streams of the emulated cameras need plausible pictures,
    not per-view highlights. Lighting is done on linear albedo and written back as sRGB. Both faces of
    thin parts (leaves, petals) take the sun, as translucent leaves do.
    """
    linear = material.linear_albedo()
    sun = np.abs(normals @ TO_SUN.astype(np.float32))[:, None]     # |cos| averages 1/2 over facings
    lit = np.clip(linear[None, :] * EXPOSURE * (SKY + (1.0 - SKY) * 2.0 * sun), 0.0, 1.0)
    srgb = np.where(lit <= 0.0031308, lit * 12.92, 1.055 * lit ** (1 / 2.4) - 0.055)
    return np.hstack([srgb, np.ones((len(normals), 1), np.float32)])


def _primitive(parts: list, material, colours: Optional[list] = None):
    """One pyrender primitive of several parts' triangles, optionally with per-vertex `colours`."""
    import pyrender
    offsets = np.cumsum([0] + [len(p.vertices) for p in parts[:-1]])
    faces = np.vstack([p.faces + np.uint32(o) for p, o in zip(parts, offsets)])
    return pyrender.Primitive(positions=np.vstack([p.vertices for p in parts]),
                              normals=np.vstack([p.normals for p in parts]), indices=faces, mode=4,
                              color_0=None if colours is None else np.vstack(colours).astype(np.float32),
                              material=material)


@dataclass(frozen=True, eq=False)
class _Part:
    """An object ready to draw: float32 vertices and normals (n, 3), faces (m, 3); uid its id colour."""

    vertices: np.ndarray
    faces: np.ndarray
    normals: np.ndarray
    uid: int


@dataclass(frozen=True, eq=False)
class _Batch:
    """The objects of one chunk merged into lit, normal-coloured and id-coloured meshes in the scene."""

    members: tuple
    meshes: tuple
    nodes: tuple


_shared: Optional[Renderer] = None


def shared_renderer() -> Renderer:
    """The process's renderer (one GL context per process)."""
    global _shared
    if _shared is None:
        _shared = Renderer()
    return _shared
