"""Shape quality indicators of berry point clouds, after the paper's shape evaluation.

- `min_volume_ellipsoid`: the minimum-volume enclosing ellipsoid (Khachiyan's algorithm).
- `berry_ellipsoid`: that ellipsoid for a berry: fitted to its surface (`surface_band`: the points within
  the paper's 1 mm margin of it, out of the depth noise around it), and for a single view to the seen
  half completed by its mirror image about the rim plane (`mirror_plane`).
- `roundness`: R = 1 − Σ |Δk| / (n·(abc)^(1/3)) against that ellipsoid grown by the margin (Cruz-Matías
  et al.), Δk the distance from each point to the ellipsoid surface along the ray from its centre; 1 is a
  perfect ellipsoid, lower is sharper, more irregular or noisier.
- `ellipsoid_radii`: the ellipsoid's radii normalised to unit length, for comparing berry proportions;
  `radius_along`: the distance from its centre to its surface along a direction (`radius_along_view`:
  along the view, normalised as the radii).
- `sh_spectrum`: power per degree of the spherical-harmonics expansion of the berry's radius function.
- `normal_change_rate`: N = min(e)/Σe of the local covariance eigenvalues, per point of an organised cloud.
- `berry_instances`: per-berry single views of a frame, chosen and cleaned up automatically
  (`OutlierFilter`), as the paper chose and cleaned its berries by hand.

All points are in metres; a point set is an (N, 3) array, an organised cloud (H, W, 3) with NaN holes.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Optional, Sequence

import cv2
import numpy as np
from scipy.spatial import ConvexHull, QhullError, cKDTree
from scipy.special import sph_harm_y

from sensors.frame import RIPE, STEM, RGBDFrame

MARGIN = 0.001   # m, the paper's precision margin of the enclosing ellipsoid
# How the margin enters roundness. "grown": the paper "add[s] a 1mm precision margin to the ellipsoid":
# the enclosing ellipsoid is grown by the margin along each axis, so that points a noisy or
# approximate fit leaves just outside are still held, and every Δk is measured to the grown surface.
# "tolerance": points within the margin of the (ungrown) surface count as on it, Δk − margin clipped
# at 0. The paper's wording names the ellipsoid as what the margin is added to, hence the default.
MARGIN_READINGS = ("grown", "tolerance")
MARGIN_READING = "grown"


def _as_points(points: np.ndarray, minimum: int = 4, what: str = "points") -> np.ndarray:
    p = np.asarray(points, dtype=np.float64)
    if p.ndim != 2 or p.shape[1] != 3:
        raise ValueError(f"{what} must be an (N, 3) array in metres, got shape {p.shape}")
    p = p[np.isfinite(p).all(axis=1)]
    if len(p) < minimum:
        raise ValueError(f"{what}: need at least {minimum} finite points, got {len(p)}")
    return p


# --- minimum-volume enclosing ellipsoid ---------------------------------------------------------

def _khachiyan(p: np.ndarray, tol: float, max_iter: int) -> tuple[np.ndarray, np.ndarray]:
    """Centre (d,) and shape matrix (d, d) of the minimum-volume ellipsoid {x : (x − c)ᵀ A (x − c) ≤ 1}
    enclosing the points p (N, d), every point inside.

    Khachiyan's algorithm with Todd and Yildirim's away steps (which take weight off points that
    stopped touching, so that dense point sets on an ellipsoid converge quickly), run until no point is
    farther out than (1 + tol)(d + 1) in the lifted metric.
    """
    d = p.shape[1]
    try:
        hull = p[ConvexHull(p).vertices]      # only hull vertices can touch the ellipsoid
    except QhullError:
        raise ValueError(f"points are degenerate (they span fewer than {d} dimensions): no enclosing "
                         "ellipsoid of non-zero volume") from None
    n = len(hull)
    q = np.vstack([hull.T, np.ones(n)])      # lifted points, (d+1, n)
    u = np.full(n, 1.0 / n)
    inverse = np.linalg.inv((q * u) @ q.T)
    for iteration in range(max_iter):
        if iteration % 100 == 0:              # refresh the rank-one-updated inverse now and then
            inverse = np.linalg.inv((q * u) @ q.T)
        m = np.einsum("ij,ij->j", q, inverse @ q)    # diag(qᵀ x⁻¹ q), x = q diag(u) qᵀ; Σ u m = d + 1
        if iteration < 50:                    # multiplicative steps first: fast while far from optimal
            u = u * m / (d + 1.0)
            inverse = np.linalg.inv((q * u) @ q.T)
            continue
        j = int(np.argmax(m))
        support = np.flatnonzero(u > 0)
        k = support[np.argmin(m[support])]
        if m[j] <= (1.0 + tol) * (d + 1.0) and m[k] >= (1.0 - tol) * (d + 1.0):
            break
        if m[j] - (d + 1.0) >= (d + 1.0) - m[k]:
            i, step = j, (m[j] - d - 1.0) / ((d + 1.0) * (m[j] - 1.0))
        else:                                 # away step, at most removing point k altogether
            i, step = k, max((m[k] - d - 1.0) / ((d + 1.0) * (m[k] - 1.0)), -u[k] / (1.0 - u[k]))
        u = (1.0 - step) * u
        u[i] += step
        u[u < 0] = 0.0
        # x ← (1 − step) x + step qᵢqᵢᵀ, so x⁻¹ by Sherman–Morrison instead of a new solve.
        beta = step / (1.0 - step)
        g = inverse @ q[:, i]
        inverse = (inverse - beta * np.outer(g, g) / (1.0 + beta * m[i])) / (1.0 - step)
    centre = hull.T @ u
    scatter = (hull.T * u) @ hull - np.outer(centre, centre)
    shape = np.linalg.inv(scatter) / d
    offsets = p - centre
    worst = np.einsum("ni,ij,nj->n", offsets, shape, offsets).max()
    if worst > 1.0:                           # an approximate solution: grow until all are inside
        shape /= worst
    return centre, shape


def min_volume_ellipsoid(points: np.ndarray, tol: float = 1e-3,
                         max_iter: int = 100000) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Minimum-volume ellipsoid enclosing `points` (N, 3), by Khachiyan's algorithm.

    Returns (centre (3,), radii (3,) largest first, rotation (3, 3)) in metres: the ellipsoid is
    {centre + rotation @ y : Σ (y_i / radii_i)² ≤ 1}, rotation's columns its axes (det +1).
    tol: relative optimality at which iteration stops (the volume is then within about (d/2)·tol of the
    minimum); the result is scaled so that every point lies inside.
    Raises ValueError for fewer than 4 points or coplanar points.
    """
    centre, shape = _khachiyan(_as_points(points), tol, max_iter)
    eigvals, axes = np.linalg.eigh(shape)     # ascending eigenvalues = descending radii
    if np.linalg.det(axes) < 0:
        axes[:, -1] *= -1
    return centre, 1.0 / np.sqrt(eigvals), axes


# --- half views and the berry's surface ---------------------------------------------------------

@dataclass(frozen=True)
class MirrorPlane:
    """Where the hidden half of a single view lies: the rim plane of the berry seen along `view`.

    view: unit viewing direction (3,); across: (3, 2) two unit axes perpendicular to it; rim: (3,)
    coefficients (a, b, c) of the rim's depth along view, a + (b, c)·(q − centre2), q a point's
    coordinates across the view and centre2 (2,) the silhouette's centre there."""

    view: np.ndarray
    across: np.ndarray
    centre2: np.ndarray
    rim: np.ndarray

    def mirror(self, points: np.ndarray) -> np.ndarray:
        """The points (N, 3) mirrored along the view about the rim plane: the hidden half (N, 3)."""
        p = np.asarray(points, np.float64)
        offsets = p @ self.across - self.centre2
        rim_depth = self.rim[0] + offsets @ self.rim[1:]
        return p + 2.0 * (rim_depth - p @ self.view)[:, None] * self.view

    def complete(self, points: np.ndarray) -> np.ndarray:
        """The seen points and their mirror image (2N, 3): the whole berry."""
        p = np.asarray(points, np.float64)
        return np.vstack([p, self.mirror(p)])


def view_axes(points: np.ndarray, view: Optional[np.ndarray] = None) -> tuple[np.ndarray, np.ndarray]:
    """(unit viewing direction (3,), two unit axes across it (3, 2)) of a single view of points (N, 3).
    view: by default the ray from the camera (the origin of the points' frame) to the centroid."""
    p = _as_points(points, minimum=1, what="half-view points")
    v = np.mean(p, axis=0) if view is None else np.asarray(view, dtype=np.float64)
    norm = np.linalg.norm(v)
    if view is None and norm <= np.linalg.norm(p - p.mean(axis=0), axis=1).max():
        raise ValueError("half view needs a viewing direction: pass view=, or points in the camera frame "
                         "(the camera, at the origin, must lie outside the berry)")
    if not np.isfinite(norm) or norm == 0:
        raise ValueError("view must be a non-zero direction")
    v = v / norm
    across = np.linalg.svd(np.eye(3) - np.outer(v, v))[0][:, :2]
    return v, across


def mirror_plane(points: np.ndarray, view: Optional[np.ndarray] = None,
                 silhouette: Optional[np.ndarray] = None, inner: float = 0.9) -> MirrorPlane:
    """The rim plane about which a single view (N, 3) mirrors into the whole berry.

    Seen along the view, the surface a single view shows ends at the rim, where the lines of sight
    graze it; mirroring each seen point along the view about the rim's plane gives the hidden half.
    The rim cannot be read off the points: depth changes fastest there, and there the clean-up takes
    pixels off and sensors mix foreground and background. So it is fitted. Cut the silhouette into
    chords across its long axis; a point at offset x from the middle of its chord of half-length w
    lies h = sqrt(w² − x²) from the chord's end, and on a surface whose cross-sections are ellipses
    (an ellipsoid exactly, and a lathed berry of any profile) its depth is the rim's minus κ·h, κ the
    depth of the berry over its width. A least-squares fit of depth = rim plane − κ·h to the points
    gives the plane, averaging out depth noise; only points with (x/w)² <= inner take part, away from
    the rim.

    silhouette: points (M, 3) on the lines of sight of the berry's image (e.g. the rays of its mask's
    pixels, any length): the silhouette is their projection at the points' distance. By default the
    points' own projection, which a clean-up that eroded the rim makes a little narrow.
    """
    p = _as_points(points, minimum=10, what="half-view points")
    v, across = view_axes(p, view)
    outline = p if silhouette is None else _as_points(silhouette, minimum=3, what="silhouette")
    if silhouette is not None:   # each ray met at the plane across the view through the centroid
        along = outline @ v
        if np.any(along <= 0):
            raise ValueError("silhouette points must lie in front of the camera (positive along the view)")
        outline = outline * ((p.mean(axis=0) @ v) / along)[:, None]
    flat_outline = outline @ across
    centre2 = flat_outline.mean(axis=0)
    offsets = p @ across - centre2
    depth = p @ v
    _, axes2 = np.linalg.eigh(np.cov((flat_outline - centre2).T))
    # Chords across the silhouette's long axis, and along it: where something hides part of the
    # berry (its calyx, a leaf) the silhouette's edge there is no rim, and the chords that run into it
    # misfit, so the direction whose chords fit better is kept.
    fits = [_chord_fit(flat_outline - centre2, offsets, depth, chords, silhouette is not None, inner)
            for chords in (axes2[:, ::-1], axes2)]
    fit, h, _ = min(fits, key=lambda f: f[2])
    # Seen from a point, not from infinity, the rim lies in front of the chords' middles by about
    # D²/d (D the depth seen in front of it, d its distance: r²/d for a sphere): put the plane there.
    rim = fit[:3].copy()
    seen_depth = max(-fit[3], 0.0) * np.max(h, initial=0.0)      # depth falls towards the middle
    if rim[0] > 0:
        rim[0] += seen_depth ** 2 / rim[0]
    return MirrorPlane(view=v, across=across, centre2=centre2, rim=rim)


def _chord_fit(outline: np.ndarray, offsets: np.ndarray, depth: np.ndarray, axes: np.ndarray,
               pixels: bool, inner: float) -> tuple[np.ndarray, np.ndarray, float]:
    """Least-squares fit of depth = a + b·offset − κ·h, chords along axes[:, 1] one per strip of axes[:, 0].
    outline: (M, 2) silhouette and offsets: (N, 2) points, across the view, from the silhouette's
    centre; pixels: the outline samples pixel centres, half a pixel inside the edge. Returns (a, b1, b2,
    −κ), h (N,) of the points in the chords, and the rms residual of the points fitted."""
    sil = outline @ axes
    spacing = max(float(np.median(cKDTree(sil).query(sil, k=2)[0][:, 1])), 1e-9)
    width = 1.5 * spacing
    strip = np.floor(sil[:, 0] / width).astype(np.int64)
    first = strip.min()
    count = strip.max() - first + 1
    lo = np.full(count, np.inf)
    hi = np.full(count, -np.inf)
    np.minimum.at(lo, strip - first, sil[:, 1])
    np.maximum.at(hi, strip - first, sil[:, 1])
    local = offsets @ axes
    j = np.floor(local[:, 0] / width).astype(np.int64) - first
    ok = (j >= 0) & (j < count)
    j = np.clip(j, 0, count - 1)
    ok &= np.isfinite(lo[j])
    mid = np.where(ok, (lo[j] + hi[j]) / 2, 0.0)
    half = np.where(ok, (hi[j] - lo[j]) / 2 + (spacing / 2 if pixels else 0.0), 1.0)
    level = np.clip((local[:, 1] - mid) ** 2 / np.maximum(half, 1e-12) ** 2, 0.0, 1.0)
    h = np.where(ok, half * np.sqrt(1.0 - level), 0.0)
    use = ok & (level <= inner)
    if use.sum() < 10:
        use = ok if ok.sum() >= 10 else np.ones(len(depth), bool)
    design = np.column_stack([np.ones(len(depth)), offsets, h])[use]
    fit, *_ = np.linalg.lstsq(design, depth[use], rcond=None)
    rms = float(np.sqrt(np.mean((design @ fit - depth[use]) ** 2)))
    return fit, h[use], rms


def complete_half_view(points: np.ndarray, view: Optional[np.ndarray] = None,
                       silhouette: Optional[np.ndarray] = None) -> np.ndarray:
    """The berry seen from one side, completed by the mirror image of the seen half: (2N, 3).
    See mirror_plane for view and silhouette."""
    return mirror_plane(points, view, silhouette).complete(points)


def surface_band(points: np.ndarray, view: Optional[np.ndarray] = None, margin: float = MARGIN,
                 radius: float = 0.004, passes: int = 2, most: int = 256) -> np.ndarray:
    """Which points (N,) bool of a single view lie within `margin` (m) of the berry's surface.

    A depth sensor's noise lies along its rays, so a noisy berry is a shell of points scattered in
    depth about its surface, and the minimum-volume ellipsoid holding them all grows with the noise,
    not with the berry. The paper kept by hand "only the points being part of the strawberry
    shape/surface" and gives its precision as a 1 mm margin. Here the surface near each point is the
    least-squares plane of depth (along the view) over the points within `radius` of it across the
    view (at most `most`), and a point is on the surface when its distance from that plane, along the
    plane's normal, is within the margin; a second pass fits the planes to the points the first kept.
    Along the normal, because at the rim the rays graze the surface and depth noise moves points
    along it, not off it. Why 4 mm: at the paper's σ = 5 mm and 0.66 mm pixels (871 px over 60° at
    0.5 m) a 4 mm disc holds about 115 points, so the plane's own noise is about 0.5 mm, and its sag
    below a berry's 12 mm radius of curvature, ρ²/4R, about 0.3 mm: both inside the margin. The disc
    is metric, so every sensor is judged over the same patch of berry whatever its pixel size.
    Noise-free points of a smooth berry all lie on the surface.
    """
    p = _as_points(points, minimum=4, what="surface points")
    v, across = view_axes(p, view)
    flat = p @ across
    depth = p @ v
    dist, index = cKDTree(flat).query(flat, k=min(most, len(p)), distance_upper_bound=radius)
    near = np.isfinite(dist)
    index = np.where(near, index, 0)
    x = np.where(near[..., None], flat[index] - flat[:, None, :], 0.0)
    z = depth[index]
    design = np.concatenate([np.ones(x.shape[:2] + (1,)), x], axis=2)    # plane: z = a + b·x
    on = np.ones(len(p), bool)
    for _ in range(passes):
        w = (near & on[index]).astype(np.float64)
        wd = design * w[..., None]
        gram = np.einsum("nki,nkj->nij", wd, design) + 1e-12 * np.eye(3)
        coef = np.linalg.solve(gram, np.einsum("nki,nk->ni", wd, z)[..., None])[..., 0]
        slope = coef[:, 1:]
        distance = np.abs(depth - coef[:, 0]) / np.sqrt(1.0 + np.sum(slope * slope, axis=1))
        on = distance <= margin
    return on


def align_long_axis(points: np.ndarray) -> np.ndarray:
    """Points centred on their centroid and rotated so that their longest principal axis is z."""
    p = _as_points(points)
    centred = p - p.mean(axis=0)
    _, vecs = np.linalg.eigh(np.cov(centred.T))   # ascending variance: last column is the long axis
    if np.linalg.det(vecs) < 0:
        vecs[:, 0] *= -1
    return centred @ vecs


def ray_deviations(points: np.ndarray, centre: np.ndarray, radii: np.ndarray,
                   rotation: np.ndarray) -> np.ndarray:
    """Δk per point (N,): distance, along the ray from the ellipsoid centre through the point, from the
    point to the ellipsoid surface (metres; positive inside, negative outside)."""
    local = (np.asarray(points, np.float64) - centre) @ rotation
    reach = np.linalg.norm(local, axis=1)
    scaled = np.linalg.norm(local / radii, axis=1)   # 1 on the surface
    with np.errstate(divide="ignore", invalid="ignore"):
        dk = reach * (1.0 / scaled - 1.0)
    return np.where(scaled > 0, dk, np.min(radii))   # a point at the centre lies the shortest radius in


@dataclass(frozen=True)
class Ellipsoid:
    """The enclosing ellipsoid of a berry's surface: centre (3,), radii (3,) largest first, rotation
    (3, 3), all metres; and, for single views, the mirror plane that completed it (else None)."""

    centre: np.ndarray
    radii: np.ndarray
    rotation: np.ndarray
    mirror: Optional[MirrorPlane] = None


def berry_ellipsoid(points: np.ndarray, half: bool = False, view: Optional[np.ndarray] = None,
                    silhouette: Optional[np.ndarray] = None, margin: float = MARGIN,
                    surface: bool = True) -> Ellipsoid:
    """The minimum-volume ellipsoid enclosing a berry's surface (points (N, 3), metres).

    surface: for a single view (half=True), fit it to the points within `margin` of the surface only
    (surface_band), so that depth noise does not grow it; False fits all points. A full scan
    (half=False) has no single surface to band, and is always fitted whole. half: a single view,
    completed by its mirror image about the rim plane (mirror_plane; view and silhouette as there)
    before the fit.
    """
    seen = _as_points(points, minimum=10, what="berry points")
    on, mirror = _surface_and_mirror(seen, half, view, silhouette, margin, surface)
    return Ellipsoid(*min_volume_ellipsoid(_completed(on, mirror)), mirror=mirror)


def _surface_and_mirror(seen: np.ndarray, half: bool, view: Optional[np.ndarray], silhouette: Optional[np.ndarray],
                        margin: float, surface: bool) -> tuple[np.ndarray, Optional[MirrorPlane]]:
    """The points berry_ellipsoid fits (the surface band of a single view when surface=True) and the
    mirror plane that completes a single view (None for a full scan)."""
    on = seen
    if surface and half:
        keep = surface_band(seen, view, margin)
        if keep.sum() >= 10:
            on = seen[keep]
    return on, mirror_plane(on, view, silhouette) if half else None


def roundness(points: np.ndarray, half: bool = False, margin: float = MARGIN,
              view: Optional[np.ndarray] = None, reading: str = MARGIN_READING,
              silhouette: Optional[np.ndarray] = None, surface: bool = True) -> float:
    """Roundness R = 1 − Σ |Δk| / (n·(abc)^(1/3)) of a berry point set (N, 3) in metres.

    The ellipsoid is the minimum-volume one enclosing the berry's surface (berry_ellipsoid: the points
    within the margin of it, completed by their mirror image for a single view, half=True); Δk is each
    point's distance to its surface along the ray from the centre, every point counted (inside or out),
    with the precision margin (metres) as `reading` says (MARGIN_READINGS): "grown" measures to the
    ellipsoid grown by `margin`, "tolerance" counts a point within `margin` of the surface as on it.
    Depth noise lowers R where it moves points off the ellipsoid, a deformed shape by how far the
    surface departs from it. 1 is a perfect ellipsoid. R does not change under rotation,
    so the paper's alignment of the berry to its long axis is needed only for the radii's order and
    the spectrum (sh_spectrum aligns).
    """
    seen = _as_points(points, minimum=10, what="roundness points")
    e = berry_ellipsoid(seen, half, view, silhouette, margin, surface)
    return _roundness(seen, e, margin, reading)


def _roundness(seen: np.ndarray, e: Ellipsoid, margin: float, reading: str = MARGIN_READING) -> float:
    radii = e.radii
    if reading == "grown":
        radii = radii + margin
        dk = np.abs(ray_deviations(seen, e.centre, radii, e.rotation))
    elif reading == "tolerance":
        dk = np.maximum(np.abs(ray_deviations(seen, e.centre, radii, e.rotation)) - margin, 0.0)
    else:
        raise ValueError(f"margin reading {reading!r}: use one of {', '.join(MARGIN_READINGS)}")
    return float(1.0 - dk.mean() / np.cbrt(np.prod(radii)))


def _unit_radii(radii: np.ndarray) -> np.ndarray:
    radii = np.sort(radii)
    return radii / np.linalg.norm(radii)


def radius_along(e: Ellipsoid, direction: np.ndarray) -> float:
    """The distance (m) from the ellipsoid's centre to its surface along `direction` (3,), a vector of
    any length. Along the view it is what a sensor's errors along its rays shorten or lengthen, whether
    or not it is one of the radii (the berry's half-depth only when the view lies along an axis)."""
    d = np.asarray(direction, np.float64)
    norm = np.linalg.norm(d)
    if not np.isfinite(norm) or norm == 0:
        raise ValueError("direction must be a non-zero vector")
    local = e.rotation.T @ (d / norm)
    return float(1.0 / np.sqrt(np.sum((local / e.radii) ** 2)))


def radius_along_view(e: Ellipsoid, points: np.ndarray) -> float:
    """The ellipsoid's radius along the ray from the camera (the origin) to the centroid of `points`
    (N, 3, camera frame, metres), over the radii's Euclidean norm: BerryShape.along."""
    return radius_along(e, np.mean(points, axis=0)) / float(np.linalg.norm(e.radii))


def ellipsoid_radii(points: np.ndarray, half: bool = False, view: Optional[np.ndarray] = None,
                    silhouette: Optional[np.ndarray] = None, surface: bool = True) -> np.ndarray:
    """Radii (3,) of the berry's enclosing ellipsoid (berry_ellipsoid), smallest first, normalised to
    unit Euclidean length (as the paper's [0.47, 0.53, 0.70] for high-quality scans), so berries of any
    size compare."""
    return _unit_radii(berry_ellipsoid(points, half, view, silhouette, surface=surface).radii)


# --- spherical harmonics ------------------------------------------------------------------------

def real_sph_harm(degree: int, order: int, polar: np.ndarray, azimuth: np.ndarray) -> np.ndarray:
    """Orthonormal real spherical harmonic Y_degree^order at angles (radians, polar from +z)."""
    y = sph_harm_y(degree, abs(order), polar, azimuth)
    if order > 0:
        return np.sqrt(2.0) * (-1.0) ** order * y.real
    if order < 0:
        return np.sqrt(2.0) * (-1.0) ** order * y.imag
    return y.real


def sh_basis(degree: int, polar: np.ndarray, azimuth: np.ndarray) -> np.ndarray:
    """Design matrix (N, (degree+1)²) of the real harmonics, columns ordered (l, m) with m = −l..l."""
    return np.stack([real_sph_harm(l, m, polar, azimuth)
                     for l in range(degree + 1) for m in range(-l, l + 1)], axis=-1)


def sh_fit(polar: np.ndarray, azimuth: np.ndarray, values: np.ndarray, degree: int = 10,
           smoothing: float = 1e-7) -> np.ndarray:
    """Least-squares coefficients ((degree+1)²,) of a function on the sphere sampled at (polar, azimuth).

    A berry's samples never cover the whole sphere (the calyx, occlusions), and the plain fit of degree
    10 then swings wildly where there are none; a roughness penalty smoothing·n·[l(l+1)]² on each
    degree-l coefficient (n samples) keeps it in check. Where samples are dense it shrinks coefficients
    by about 1.5 % at degree 10 and 0.05 % at degree 2, and leaves degree 0 alone.
    """
    polar, azimuth, values = (np.asarray(a, np.float64).ravel() for a in (polar, azimuth, values))
    if not (len(polar) == len(azimuth) == len(values)):
        raise ValueError("polar, azimuth and values must have the same length")
    basis = sh_basis(degree, polar, azimuth)
    l = np.concatenate([np.full(2 * k + 1, float(k)) for k in range(degree + 1)])
    penalty = smoothing * len(values) * (l * (l + 1.0)) ** 2
    return np.linalg.solve(basis.T @ basis + np.diag(penalty), basis.T @ values)


def sh_power(coefficients: np.ndarray) -> np.ndarray:
    """Power per degree (degree+1,): Σ_m c_lm² for each degree l of coefficients ordered as sh_basis."""
    c = np.asarray(coefficients, np.float64)
    degree = int(round(np.sqrt(len(c)))) - 1
    if (degree + 1) ** 2 != len(c):
        raise ValueError(f"{len(c)} coefficients is not (degree+1)² for any degree")
    return np.array([np.sum(c[l * l:(l + 1) ** 2] ** 2) for l in range(degree + 1)])


def sh_spectrum(points: np.ndarray, degree: int = 10, half: bool = False,
                view: Optional[np.ndarray] = None, silhouette: Optional[np.ndarray] = None,
                margin: float = MARGIN, surface: bool = False) -> np.ndarray:
    """Spherical-harmonics power spectrum (degree+1,) of a berry's shape (points (N, 3), metres).

    The berry (completed, when half=True, by the mirror image berry_ellipsoid finds with the same view,
    silhouette, margin and surface: surface=True gives describe_berry's spectrum, whose rim plane is
    fitted to the surface band; False fits it to every point, which holds up better when noise is
    large against the berry) is centred and aligned to its long axis;
    its radius function r(θ, φ), normalised by the mean radius so that sizes compare, is expanded in
    real harmonics up to `degree`. Degree 0 carries the size, 2 the elongation, high degrees roughness
    and noise.
    """
    seen = _as_points(points, minimum=10, what="berry points")
    _, mirror = _surface_and_mirror(seen, half, view, silhouette, margin, surface)    # no ellipsoid needed
    return _spectrum(_completed(seen, mirror), degree)


def _completed(points: np.ndarray, mirror: Optional[MirrorPlane]) -> np.ndarray:
    """A berry's points with their mirror image about the rim plane (single views); as they are without one."""
    return mirror.complete(points) if mirror is not None else points


def _spectrum(full: np.ndarray, degree: int) -> np.ndarray:
    p = align_long_axis(full)
    r = np.linalg.norm(p, axis=1)
    keep = r > 0
    p, r = p[keep], r[keep]
    polar = np.arccos(np.clip(p[:, 2] / r, -1.0, 1.0))
    azimuth = np.arctan2(p[:, 1], p[:, 0])
    return sh_power(sh_fit(polar, azimuth, r / r.mean(), degree))


# --- normal change rate -------------------------------------------------------------------------

def normal_change_rate(points: np.ndarray, window: int = 5, radius: Optional[float] = None,
                       min_neighbours: int = 5) -> np.ndarray:
    """Normal change rate N = min(e)/(e1+e2+e3) per point of an organised cloud (H, W, 3) → (H, W) float32.

    e are the eigenvalues of the covariance of the point's neighbourhood: the valid points of the
    window × window patch around it on the grid, and within `radius` metres of it when radius is given.
    0 on a plane, up to 1/3 for isotropic scatter; NaN where the point is missing or has fewer than
    min_neighbours neighbours.
    """
    p = np.asarray(points, np.float64)
    if p.ndim != 3 or p.shape[2] != 3:
        raise ValueError(f"normal_change_rate needs an organised cloud (H, W, 3), got shape {p.shape}")
    if window < 3 or window % 2 == 0:
        raise ValueError(f"window must be an odd number of pixels >= 3, got {window}")
    h, w, _ = p.shape
    k = window // 2
    valid = np.isfinite(p).all(axis=2)
    grid = np.where(valid[..., None], p, 0.0)
    padded = np.pad(grid, ((k, k), (k, k), (0, 0)))
    padded_valid = np.pad(valid, k)
    count = np.zeros((h, w))
    first = np.zeros((h, w, 3))
    second = np.zeros((h, w, 3, 3))
    # One shifted copy per window offset, offsets relative to the centre point so that the sums
    # stay well conditioned at a metre from the camera.
    for dy in range(window):
        for dx in range(window):
            offset = padded[dy:dy + h, dx:dx + w] - grid
            ok = padded_valid[dy:dy + h, dx:dx + w] & valid
            if radius is not None:
                ok &= np.einsum("hwi,hwi->hw", offset, offset) <= radius * radius
            offset *= ok[..., None]
            count += ok
            first += offset
            second += offset[..., :, None] * offset[..., None, :]
    n = np.maximum(count, 1.0)[..., None]
    mean = first / n
    cov = second / n[..., None] - mean[..., :, None] * mean[..., None, :]
    eig = np.clip(np.linalg.eigvalsh(cov), 0.0, None)
    total = eig.sum(axis=-1)
    with np.errstate(divide="ignore", invalid="ignore"):
        rate = np.where(total > 0, eig[..., 0] / total, 0.0)
    rate[(count < min_neighbours) | ~valid] = np.nan
    return rate.astype(np.float32)


# --- berry instances ----------------------------------------------------------------------------

@dataclass(frozen=True)
class OutlierFilter:
    """Automatic clean-up of a berry's points, in place of the paper's manual one ("to only keep the
    points being part of the strawberry shape/surface"), step by step in the order of the fields. The
    last step, keeping the surface within the 1 mm margin, belongs to the ellipsoid fit (surface_band):
    roundness still counts every point left here, so that it feels the noise as the paper's does."""

    # A berry whose outline borders something nearer the camera (a leaf, another berry, the image edge;
    # not its own calyx or a thin stalk) on more than this share of its length is partly hidden: its
    # single view is not half a berry, so it is skipped, as a person measuring berries would.
    max_occluded: float = 0.25
    erode: int = 1              # px off the mask's border, where mixed pixels put background on the berry
    reach: float = 0.04         # m from the median point: no farther point is on a berry (45 mm at most)
    # PCL's StatisticalOutlierRemoval: points whose mean distance to their `neighbours` nearest is over
    # the mean by `std_ratio` standard deviations are dropped (isolated flying pixels).
    neighbours: int = 8
    std_ratio: float = 2.0
    min_points: int = 80        # berries with fewer points left are skipped


def remove_outliers(points: np.ndarray, params: OutlierFilter = OutlierFilter()) -> np.ndarray:
    """The points (M, 3) of (N, 3) that survive the reach gate and statistical outlier removal."""
    p = np.asarray(points, np.float64)
    p = p[np.isfinite(p).all(axis=1)]
    if len(p) == 0:
        return p
    p = p[np.linalg.norm(p - np.median(p, axis=0), axis=1) <= params.reach]
    if len(p) <= params.neighbours:
        return p
    dist, _ = cKDTree(p).query(p, k=params.neighbours + 1)
    spread = dist[:, 1:].mean(axis=1)
    return p[spread <= spread.mean() + params.std_ratio * spread.std()]


def frame_cloud(frame: RGBDFrame, truth_depth: bool = False) -> np.ndarray:
    """Organised cloud (H, W, 3) float32 metres of a frame's sensor depth, or of its noise-free truth
    depth (truth_depth=True, emulated frames); NaN where there is no depth."""
    if not truth_depth:
        return frame.points()
    if frame.truth is None:
        raise ValueError("truth depth needs an emulated frame with ground truth (frame.truth is None)")
    depth = np.where(frame.truth.depth > 0, frame.truth.depth, np.nan)
    return (frame.depth_intrinsics.rays() * depth[..., None]).astype(np.float32)


def occluded_outline(region: np.ndarray, depth: np.ndarray, step: float = 0.001) -> float:
    """Fraction of a region's outline (region (H, W) bool) that borders, across it, a pixel nearer to
    the camera than the region's own pixel by more than `step` metres, or the image edge: how much of
    the object something else hides. depth: (H, W) metres, 0 or NaN where unknown: an unknown neighbour
    never hides, and an outline pixel without depth of its own (a sensor's hole at the rim) is left out."""
    region = region.astype(bool)
    d = np.where(np.isfinite(depth) & (depth > 0), depth, np.inf)
    inside = region & np.isfinite(d)
    h, w = inside.shape
    pad_in = np.pad(region, 1, constant_values=False)
    pad_d = np.pad(d, 1, constant_values=0.0)         # beyond the image edge: "nearer", it hides
    outline = np.zeros_like(inside)
    hidden = np.zeros_like(inside)
    for dy in (-1, 0, 1):
        for dx in (-1, 0, 1):
            if dy == dx == 0:
                continue
            out = ~pad_in[1 + dy:1 + dy + h, 1 + dx:1 + dx + w] & inside
            outline |= out
            hidden |= out & (pad_d[1 + dy:1 + dy + h, 1 + dx:1 + dx + w] < d - step)
    n = outline.sum()
    if n:
        return float(hidden.sum() / n)
    return 0.0 if inside.any() else 1.0       # a rim of holes alone hides nothing; no depth at all: unknown


@dataclass(frozen=True)
class BerryView:
    """One berry as a single view sees it. points: (N, 3) metres, camera frame, cleaned up;
    silhouette: (M, 3) unit rays of every pixel of its instance mask (before any erosion); occluded:
    the fraction of its outline something nearer hides."""

    points: np.ndarray
    silhouette: np.ndarray
    occluded: float


def berry_instances(frame: RGBDFrame, mask: Optional[np.ndarray] = None, classes: Sequence[int] = (RIPE,),
                    truth_depth: bool = False, params: OutlierFilter = OutlierFilter()) -> dict[int, BerryView]:
    """Per-berry single views {instance id: BerryView} of one frame, cleaned up (OutlierFilter).

    Berries come from the frame's ground-truth instances of the given classes (ripe strawberries by
    default), or from `mask` on real data: an (H, W) bool mask, split into connected regions, or an
    integer instance map (0 = none). truth_depth=True takes the noise-free truth depth instead of the
    measured one. Occlusion is judged on the truth depth and labels where there are some (the scene as
    it is; stems and calyces do not count as hiding), else on the measured depth. Berries hidden beyond params.max_occluded, or left with fewer than
    params.min_points points, are skipped.
    """
    h, w = frame.depth.shape
    if mask is not None:
        mask = np.asarray(mask)
        if mask.shape != (h, w):
            raise ValueError(f"mask shape {mask.shape} does not match the depth image {(h, w)}")
        if mask.dtype == bool:
            _, ids = cv2.connectedComponents(mask.astype(np.uint8), connectivity=8)
        else:
            ids = mask.astype(np.int64)
    else:
        if frame.truth is None:
            raise ValueError("frame has no ground truth: pass a label mask (mask=) to find its berries")
        ids = np.where(np.isin(frame.truth.labels, list(classes)), frame.truth.instances, 0).astype(np.int64)
    cloud = frame_cloud(frame, truth_depth)
    if frame.truth is not None:     # a berry's own calyx and stalk, and other thin stems, hide little
        scene_depth = np.where(frame.truth.labels == STEM, 0.0, frame.truth.depth)
    else:
        scene_depth = frame.depth_m()
    rays = frame.depth_intrinsics.rays()
    finite = np.isfinite(cloud).all(axis=2)
    kernel = np.ones((2 * params.erode + 1,) * 2, np.uint8) if params.erode > 0 else None
    berries = {}
    for instance in np.unique(ids[ids > 0]):
        whole = (ids == instance).astype(np.uint8)
        occluded = occluded_outline(whole > 0, scene_depth)
        if occluded > params.max_occluded:
            continue
        region = cv2.erode(whole, kernel) if kernel is not None else whole
        pts = remove_outliers(cloud[(region > 0) & finite], params)
        if len(pts) >= params.min_points:
            silhouette = rays[whole > 0].astype(np.float64)
            silhouette /= np.linalg.norm(silhouette, axis=1, keepdims=True)
            berries[int(instance)] = BerryView(pts, silhouette, occluded)
    return berries


@dataclass(frozen=True)
class BerryShape:
    """Shape indicators of one berry: roundness, normalised radii (3,) smallest first, SH power
    spectrum (degree+1,), the number of points they came from, the berry's distance: the median
    depth of those points (m, along the optical axis), on which a sensor's resolution of its relief
    depends; and along: the ellipsoid's radius along the view (radius_along the ray from the camera to
    the points' centroid), normalised as the radii are: what a sensor's errors along its rays shorten,
    whether or not it is the smallest radius."""

    roundness: float
    radii: np.ndarray
    spectrum: np.ndarray
    points: int
    distance: float = float("nan")
    along: float = float("nan")


def describe_berry(berry: np.ndarray | BerryView, half: bool = True, degree: int = 10,
                   margin: float = MARGIN, reading: str = MARGIN_READING, surface: bool = True) -> BerryShape:
    """All shape indicators of one berry: a BerryView, or a point set (N, 3) in the camera frame
    (half: a single view; surface: fit the ellipsoid to the surface within the margin, berry_ellipsoid).
    The spectrum is that of every point, completed by the same mirror as the ellipsoid's."""
    silhouette = berry.silhouette if isinstance(berry, BerryView) else None
    seen = _as_points(berry.points if isinstance(berry, BerryView) else berry, minimum=10, what="berry points")
    e = berry_ellipsoid(seen, half, silhouette=silhouette, margin=margin, surface=surface)
    return BerryShape(roundness=_roundness(seen, e, margin, reading), radii=_unit_radii(e.radii),
                      spectrum=_spectrum(_completed(seen, e.mirror), degree), points=len(seen),
                      distance=float(np.median(seen[:, 2])), along=radius_along_view(e, seen))
