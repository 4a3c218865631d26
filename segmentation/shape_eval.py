"""The paper's shape evaluation over any set of cameras or recordings: how much berry shape each keeps.

    from segmentation.shape_eval import evaluate_shape, write_report
    results = evaluate_shape(["truth", "emulated://paper?reflectance=0", "emulated://d435"],
                             positions=[1.0, 1.2, 1.4], seed=0)
    write_report(results, "shape-eval/")     # table.md, table.csv, by_distance.csv, spectral_profile.png, …

A source is a camera URI (`emulated://…`, `replay://…`, a real device) or `truth` — the noise-free
truth depth of an emulated camera (`truth` alone means emulated://paper's, `truth:URI` another's).
Emulated cameras are moved along the row to each position; any other camera gives its next frame per
stop (a recording: its stops in order). Every ripe berry of every frame that nothing hides is cleaned
up (segmentation.shape.berry_instances) and described by roundness, normalised ellipsoid radii and its
spherical-harmonics spectrum; the table gives mean ± sd roundness and mean radii per source, and each
source's mean roundness and smallest radius over those of emulated://paper?reflectance=0 on the same
berries (same stop, same berry id), beside the same ratios of the paper's rows.
"""
from __future__ import annotations

import csv
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable, Iterator, Optional, Sequence

import matplotlib
import numpy as np
from matplotlib.figure import Figure
from matplotlib.patches import Rectangle
from threadpoolctl import threadpool_limits
from tqdm import tqdm

from sensors.errors import CameraDisconnected
from sensors.frame import RIPE, RGBDFrame
from sensors.motion import frames_at
from sensors.uri import parse_uri
from segmentation.shape import (MARGIN_READING, BerryShape, BerryView, OutlierFilter, berry_instances, describe_berry,
                                frame_cloud, normal_change_rate)
from segmentation.stops import camera_and_platform

TRUTH = "truth"
TRUTH_CAMERA = "emulated://paper?reflectance=0"

# How a single view is measured. The paper fits "the minimum volume ellipsoid ... which holds all the
# points" and "compensate[s] for partial views by using only half of the ellipsoid". COMPLETED: the
# view is completed by its mirror image about the rim plane and the ellipsoid fitted to its surface
# within the 1 mm margin (segmentation.shape.berry_ellipsoid), so that half a berry scores as the whole
# and depth noise does not grow the ellipsoid. AS_SEEN: the ellipsoid holds every cleaned point of the
# view as it is seen, which lies on its half facing the camera: a cap, which noise thickens across the
# berry's depth. Both give the paper's radii for its own simulated sensor (σ = 5 mm), and AS_SEEN its
# roundness more nearly; as noise thickens only the caps, the ratios of a low-noise sensor to that
# simulated one are not the same in the two readings (README, "The paper's ellipsoid read as seen").
COMPLETED, AS_SEEN = INSTRUMENTS = ("completed", "as-seen")

# The paper's Table of average shape characteristics: roundness mean, sd, normalised radii.
PAPER = {
    "scans": (0.80, 0.02, (0.47, 0.53, 0.70)),
    "simu - reflectance": (0.52, 0.07, (0.42, 0.55, 0.72)),
    "simu w/ reflectance": (0.29, 0.12, (0.29, 0.49, 0.82)),
    "ToF": (0.51, 0.10, (0.38, 0.56, 0.73)),
    "stereo": (0.23, 0.11, (0.15, 0.62, 0.77)),
}


@dataclass(frozen=True)
class ShapeSource:
    """Where berries come from. name: as the user gave it; uri: the camera opened; truth: measure the
    camera's noise-free truth depth instead of its sensor depth."""

    name: str
    uri: str
    truth: bool = False


def parse_source(text: str, seed: Optional[int] = None) -> ShapeSource:
    """A source from `truth`, `truth:URI` or a camera URI; seed is added to emulated URIs lacking one."""
    text = text.strip()
    truth = text == TRUTH or text.startswith(TRUTH + ":")
    uri = TRUTH_CAMERA if text == TRUTH else text[len(TRUTH) + 1:] if truth else text
    if not uri:
        raise ValueError(f"source {text!r}: give a camera URI after truth:, e.g. truth:emulated://d435")
    parsed = parse_uri(uri)
    if parsed.scheme == "emulated" and seed is not None and "seed" not in parsed.options:
        uri += ("&" if "?" in uri else "?") + f"seed={int(seed)}"
    return ShapeSource(name=text, uri=uri, truth=truth)


def paper_counterpart(source: ShapeSource, model: str = "") -> Optional[str]:
    """The row of the paper's table a source stands for, by what kind of sensor it is (or None)."""
    if source.truth:
        return "scans"
    kind = f"{source.uri} {model}".lower()
    if "paper" in kind:
        off = "reflectance=0" in source.uri.replace(" ", "").lower()
        return "simu - reflectance" if off else "simu w/ reflectance"
    if "dcam710" in kind or "zense" in kind:
        return "ToF"
    if "d435" in kind:
        return "stereo"
    return None


@dataclass
class SourceShapes:
    """The berries of one source. berries: their shape indicators; keys: (stop, berry id) of each, so
    that sources compare on the same berries; frames: frames measured; model: the device model;
    example: (organised points (H, W, 3), ripe berry instance ids (H, W)) of the frame with the most
    berry points, for pictures; instrument: how single views were measured (INSTRUMENTS)."""

    source: ShapeSource
    berries: list[BerryShape] = field(default_factory=list)
    keys: list[tuple[int, int]] = field(default_factory=list)
    frames: int = 0
    model: str = ""
    example: Optional[tuple[np.ndarray, np.ndarray]] = None
    instrument: str = COMPLETED

    def _values(self, name: str) -> np.ndarray:
        return np.array([getattr(b, name) for b in self.berries], np.float64)

    @property
    def roundness(self) -> tuple[float, float]:
        """(mean, sd) roundness; NaN without berries."""
        r = self._values("roundness")
        return (float(r.mean()), float(r.std())) if len(r) else (float("nan"), float("nan"))

    @property
    def radii(self) -> np.ndarray:
        """Mean normalised ellipsoid radii (3,), smallest first."""
        return self._values("radii").mean(axis=0) if self.berries else np.full(3, np.nan)

    @property
    def spectrum(self) -> tuple[np.ndarray, np.ndarray]:
        """(mean, sd) spherical-harmonics power per degree."""
        s = self._values("spectrum")
        return (s.mean(axis=0), s.std(axis=0)) if len(s) else (np.array([]), np.array([]))

    @property
    def paper(self) -> Optional[str]:
        return paper_counterpart(self.source, self.model)

    def relative_to(self, reference: "SourceShapes",
                    band: Optional[tuple[float, float]] = None) -> tuple[float, float, int]:
        """(mean roundness, mean smallest normalised radius) over those of `reference`, both taken on
        the berries the two sources measured alike (same stop, same berry), and how many there are;
        band: only those whose distance in the reference lies in [near, far) metres. NaN ratios when
        they share none."""
        common = self._shared(reference, band)
        return (self._mean_ratio(reference, common, lambda b: b.roundness),
                self._mean_ratio(reference, common, lambda b: b.radii[0]), len(common))

    def along_relative_to(self, reference: "SourceShapes") -> float:
        """Mean normalised radius along the view (BerryShape.along) over the reference's, on the berries
        both measured; NaN when they share none."""
        return self._mean_ratio(reference, self._shared(reference), lambda b: b.along)

    def _shared(self, reference: "SourceShapes",
                band: Optional[tuple[float, float]] = None) -> list[tuple[int, int]]:
        theirs = dict(zip(reference.keys, reference.berries))
        return [k for k in self.keys if k in theirs and (band is None or band[0] <= theirs[k].distance < band[1])]

    def _mean_ratio(self, reference: "SourceShapes", keys: list[tuple[int, int]],
                    value: Callable[[BerryShape], float]) -> float:
        if not keys:
            return float("nan")
        mine, theirs = dict(zip(self.keys, self.berries)), dict(zip(reference.keys, reference.berries))
        return float(np.mean([value(mine[k]) for k in keys]) / np.mean([value(theirs[k]) for k in keys]))


def source_stops(source: ShapeSource, positions: Sequence[float]) -> Iterator[tuple[int, RGBDFrame]]:
    """(stop index, frame), one per stop that gave a frame: an emulated camera moved to each position (m
    along the row) by its platform; any other camera's next frames, as many as there are positions or
    until it ends (a recording)."""
    with camera_and_platform(source.uri, positions[0] if positions else None) as (camera, platform):
        try:
            for stop, (_, frame) in enumerate(frames_at(camera, positions, platform)):
                if frame is not None:                     # None: a lost stop
                    yield stop, frame
        except CameraDisconnected:
            if not camera.inputs:                         # a live camera vanished; a recording ended
                raise


def source_frames(source: ShapeSource, positions: Sequence[float]) -> Iterator[RGBDFrame]:
    """The frames of source_stops."""
    return (frame for _, frame in source_stops(source, positions))


def check_instrument(instrument: str, half: bool = True) -> str:
    """The instrument, checked: one of INSTRUMENTS, and AS_SEEN only for single views (half), as a
    complete scan is always fitted whole."""
    if instrument not in INSTRUMENTS:
        raise ValueError(f"instrument {instrument!r}: use one of {', '.join(INSTRUMENTS)}")
    if instrument == AS_SEEN and not half:
        raise ValueError("instrument as-seen measures single views; complete scans (--full-scans) are always "
                         "fitted whole, so leave the instrument at completed")
    return instrument


def describe_view(berry: BerryView, instrument: str = COMPLETED, half: bool = True, degree: int = 10,
                  reading: str = MARGIN_READING) -> BerryShape:
    """The shape indicators of one berry as `instrument` (INSTRUMENTS) measures it; half: a single
    view, False: a complete scan, fitted whole."""
    check_instrument(instrument, half)
    # As seen, a single view is fitted whole, as a complete scan is.
    return describe_berry(berry, half=half and instrument == COMPLETED, degree=degree, reading=reading)


def measure_source(source: ShapeSource, positions: Sequence[float], half: bool = True, degree: int = 10,
                   params: OutlierFilter = OutlierFilter(), progress: bool = True,
                   reading: str = MARGIN_READING, instrument: str = COMPLETED) -> SourceShapes:
    """Shape indicators of every ripe berry the source sees over the stops (reading: how roundness
    takes the 1 mm margin, segmentation.shape.MARGIN_READINGS; instrument: how a single view is
    measured, INSTRUMENTS)."""
    check_instrument(instrument, half)                    # before any frame
    with threadpool_limits(1):    # many small matrices: BLAS threads only contend (10-100x slower)
        return _measure(source, positions, half, degree, params, progress, reading, instrument)


def _measure(source: ShapeSource, positions: Sequence[float], half: bool, degree: int,
             params: OutlierFilter, progress: bool, reading: str, instrument: str) -> SourceShapes:
    result = SourceShapes(source, instrument=instrument)
    best = 0
    for stop, frame in tqdm(source_stops(source, positions), total=len(positions), desc=source.name,
                            unit="stop", disable=not progress, leave=False):
        result.frames += 1
        result.model = frame.device.model
        berries = berry_instances(frame, truth_depth=source.truth, params=params)
        for instance, berry in berries.items():
            try:
                result.berries.append(describe_view(berry, instrument, half, degree, reading))
            except ValueError:
                continue                                  # degenerate after clean-up (a flat sliver)
            result.keys.append((stop, instance))
        count = sum(len(b.points) for b in berries.values())
        if count > best:
            best = count
            result.example = (frame_cloud(frame, source.truth), _berry_ids(frame))
    return result


def evaluate_shape(sources: Sequence[str], positions: Sequence[float], seed: Optional[int] = 0,
                   half: bool = True, degree: int = 10, params: OutlierFilter = OutlierFilter(),
                   progress: bool = True, reading: str = MARGIN_READING,
                   instrument: str = COMPLETED) -> list[SourceShapes]:
    """Shape indicators of each source over the same stops (positions in metres along the row of the
    farm `seed`). half: single views (the sensors); False for complete 3D scans. instrument: how a
    single view is measured (INSTRUMENTS)."""
    if not sources:
        raise ValueError("name at least one source: a camera URI, replay://FILE?camera=NAME, or truth")
    if not positions:
        raise ValueError("need at least one stop position")
    parsed = [parse_source(s, seed) for s in sources]
    return [measure_source(s, positions, half=half, degree=degree, params=params, progress=progress,
                           reading=reading, instrument=instrument) for s in parsed]


def stop_positions(start: float, step: float, count: int) -> list[float]:
    """`count` positions from `start`, `step` metres apart (the capture run's stop spacing)."""
    if count < 1:
        raise ValueError(f"--stops must be at least 1, got {count}")
    if not step > 0:
        raise ValueError(f"--step must be > 0 m, got {step}")
    return [round(start + i * step, 6) for i in range(count)]


# --- reporting ----------------------------------------------------------------------------------

REFERENCE_ROW = "simu - reflectance"   # what both studies compare sensors with (noise alone, σ = 5 mm)


def reference(results: Sequence[SourceShapes]) -> Optional[SourceShapes]:
    """The source the others are compared with: the first that stands for the paper's simulated sensor
    without reflectance (emulated://paper?reflectance=0), or None."""
    return next((r for r in results if r.paper == REFERENCE_ROW), None)


def table_rows(results: Sequence[SourceShapes]) -> list[dict]:
    """One row per source: berries, roundness mean/sd, mean radii, the ratios of mean roundness and mean
    smallest radius to those of the reference source on the same berries, and the paper's figures (and
    ratios to its simulated sensor without reflectance) beside them."""
    ref = reference(results)
    base = PAPER[REFERENCE_ROW]
    rows = []
    for r in results:
        mean, sd = r.roundness
        paper = PAPER.get(r.paper) if r.paper else None
        ratio_r, ratio_small, common = r.relative_to(ref) if ref is not None else (float("nan"),) * 2 + (0,)
        rows.append({
            "source": r.source.name, "instrument": r.instrument, "frames": r.frames, "berries": len(r.berries),
            "roundness_mean": mean, "roundness_sd": sd, "radii": [float(x) for x in r.radii],
            "relative_to": ref.source.name if ref is not None else "", "common_berries": common,
            "roundness_ratio": ratio_r, "smallest_radius_ratio": ratio_small,
            "along_view_ratio": r.along_relative_to(ref) if ref is not None else float("nan"),
            "paper_row": r.paper or "", "paper_roundness_mean": paper[0] if paper else None,
            "paper_roundness_sd": paper[1] if paper else None, "paper_radii": list(paper[2]) if paper else None,
            "paper_roundness_ratio": paper[0] / base[0] if paper else None,
            "paper_smallest_radius_ratio": paper[2][0] / base[2][0] if paper else None,
        })
    return rows


# Band edges (m) the table splits berries by: how much relief a sensor resolves depends on distance (a
# D435's disparity across a berry's depth falls from about 2 px at 0.4 m to 0.5 px at 0.8 m), and a
# rig's own distances decide which band its figures belong to.
DISTANCE_BANDS = (0.3, 0.6, 0.9, 1.2)


def distance_bands(edges: Sequence[float] = DISTANCE_BANDS) -> list[tuple[float, float]]:
    """[near, far) bands (m) from increasing edges (m): below the first, between each pair, beyond the last."""
    edges = [float(e) for e in edges]
    if not all(np.isfinite(e) and e > 0 for e in edges) or any(b <= a for a, b in zip(edges, edges[1:])):
        raise ValueError(f"distance band edges {edges} must be positive distances in metres, each larger "
                         "than the one before (e.g. 0.3 0.6 0.9)")
    bounds = [0.0, *edges, float("inf")]
    return list(zip(bounds, bounds[1:]))


def distance_rows(results: Sequence[SourceShapes], edges: Sequence[float] = DISTANCE_BANDS) -> list[dict]:
    """Per source and distance band holding berries of the reference: the ratios of table_rows on the
    berries of that band (their distance as the reference measured it). Empty without a reference."""
    ref = reference(results)
    if ref is None:
        return []
    rows = []
    for near, far in distance_bands(edges):
        if not any(near <= b.distance < far for b in ref.berries):
            continue
        for r in results:
            ratio_r, ratio_small, common = r.relative_to(ref, (near, far))
            rows.append({"source": r.source.name, "near": near, "far": far, "common_berries": common,
                         "roundness_ratio": ratio_r, "smallest_radius_ratio": ratio_small})
    return rows


def _band(near: float, far: float) -> str:
    return f"≥ {near:g} m" if not np.isfinite(far) else f"< {far:g} m" if near == 0 else f"{near:g}–{far:g} m"


def format_distance_table(results: Sequence[SourceShapes], edges: Sequence[float] = DISTANCE_BANDS) -> str:
    """The ratios ×R / ×r₁ of format_table per distance band, as Markdown ('' without a reference)."""
    rows = distance_rows(results, edges)
    if not rows:
        return ""
    bands = list(dict.fromkeys((r["near"], r["far"]) for r in rows))
    lines = ["| source | " + " | ".join(f"{_band(*b)}: berries, ×R / ×r₁" for b in bands) + " |",
             "|---|" + "---|" * len(bands)]
    for source in dict.fromkeys(r["source"] for r in rows):
        cells = [f"{r['common_berries']}, {_ratio(r['roundness_ratio'])} / {_ratio(r['smallest_radius_ratio'])}"
                 for r in rows if r["source"] == source]
        lines.append(f"| {source} | " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n\nBy distance: the same ratios on the berries at each distance from the camera " \
                              "(the reference's median depth of the berry).\n"


def _ratio(v: Optional[float]) -> str:
    return "—" if v is None or not np.isfinite(v) else f"×{v:.2f}"


def format_table(results: Sequence[SourceShapes]) -> str:
    """The shape table as Markdown, the paper's figures beside ours; ×: ratio to the simulated sensor
    without reflectance (ours on the same berries)."""
    lines = ["| source | frames | berries | roundness | ellipsoid radii | same berries | ×R | ×r₁ | ×r_view | "
             "paper (row) | paper roundness | paper radii | paper ×R | paper ×r₁ |",
             "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for row in table_rows(results):
        radii = "[" + ", ".join(f"{x:.2f}" for x in row["radii"]) + "]"
        if row["paper_roundness_mean"] is not None:
            paper = (f"{row['paper_row']} | {row['paper_roundness_mean']:.2f} ± {row['paper_roundness_sd']:.2f} | "
                     "[" + ", ".join(f"{x:.2f}" for x in row["paper_radii"]) + "] | "
                     f"{_ratio(row['paper_roundness_ratio'])} | {_ratio(row['paper_smallest_radius_ratio'])}")
        else:
            paper = "— | — | — | — | —"
        lines.append(f"| {row['source']} | {row['frames']} | {row['berries']} | "
                     f"{row['roundness_mean']:.2f} ± {row['roundness_sd']:.2f} | {radii} | {row['common_berries']} | "
                     f"{_ratio(row['roundness_ratio'])} | {_ratio(row['smallest_radius_ratio'])} | "
                     f"{_ratio(row['along_view_ratio'])} | {paper} |")
    ref = reference(results)
    note = (f"\n×R, ×r₁: mean roundness and mean smallest normalised radius over those of {ref.source.name} "
            "on the same berries (same stop, same berry); ×r_view: the same of the normalised radius along the "
            "view (the ray to each berry), which a sensor's errors along its rays shorten whichever radius it "
            "is; paper ×: the paper's rows over its simu − reflectance.\n"
            if ref is not None else "")
    if any(r.instrument == AS_SEEN for r in results):
        note += ("\nInstrument: as seen, the minimum-volume ellipsoid holding every cleaned point of each view as "
                 "it is seen (not completed by its mirror image; noise grows it).\n")
    return "\n".join(lines) + "\n" + note


def format_report(results: Sequence[SourceShapes], edges: Sequence[float] = DISTANCE_BANDS) -> str:
    """table.md: the shape table, then its ratios by distance."""
    by_distance = format_distance_table(results, edges)
    return format_table(results) + ("\n" + by_distance if by_distance else "")


def _csv_number(v: Optional[float]) -> str:
    return "" if v is None or not np.isfinite(v) else f"{v:.4f}"


def write_table_csv(results: Sequence[SourceShapes], path: str | Path) -> Path:
    path = Path(path)
    with path.open("w", newline="") as f:
        writer = csv.writer(f)
        writer.writerow(["source", "frames", "berries", "roundness_mean", "roundness_sd",
                         "radius_1", "radius_2", "radius_3", "relative_to", "common_berries", "roundness_ratio",
                         "smallest_radius_ratio", "paper_row", "paper_roundness_mean", "paper_roundness_sd",
                         "paper_roundness_ratio", "paper_smallest_radius_ratio", "instrument", "along_view_ratio"])
        num = _csv_number
        for row in table_rows(results):
            writer.writerow([row["source"], row["frames"], row["berries"], num(row["roundness_mean"]),
                             num(row["roundness_sd"]), *(num(x) for x in row["radii"]), row["relative_to"],
                             row["common_berries"], num(row["roundness_ratio"]), num(row["smallest_radius_ratio"]),
                             row["paper_row"], num(row["paper_roundness_mean"]), num(row["paper_roundness_sd"]),
                             num(row["paper_roundness_ratio"]), num(row["paper_smallest_radius_ratio"]),
                             row["instrument"], num(row["along_view_ratio"])])
    return path


def plot_spectra(results: Sequence[SourceShapes], path: str | Path) -> Path:
    """The spectral profile plot: mean spherical-harmonics power per degree (1..L, log scale) per
    source, with ±1 sd bands."""
    fig = Figure(figsize=(7, 4.5), dpi=120)
    ax = fig.subplots()
    for r in results:
        mean, sd = r.spectrum
        if len(mean) < 2:
            continue
        degrees = np.arange(1, len(mean))
        line, = ax.semilogy(degrees, mean[1:], marker="o", label=f"{r.source.name} ({len(r.berries)} berries)")
        ax.fill_between(degrees, np.clip(mean[1:] - sd[1:], mean[1:] * 1e-2, None), mean[1:] + sd[1:],
                        color=line.get_color(), alpha=0.15)
    ax.set_xlabel("spherical harmonic degree l")
    ax.set_ylabel("power Σm c²lm of r/mean(r)")
    ax.set_title("Spectral profile of berry shape")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path)
    return Path(path)


def plot_normal_change(result: SourceShapes, path: str | Path, vmax: float = 0.1,
                       window: int = 5) -> Optional[Path]:
    """Normal change rate picture of the source's example frame: the whole view and a close-up of its
    berries, on one colour scale (0 .. vmax) for every source. None when the source saw no berry."""
    if result.example is None:
        return None
    points, berries = result.example
    mask = berries > 0
    rate = normal_change_rate(points, window=window)
    top, bottom, left, right = _close_up(berries)
    cmap = matplotlib.colormaps["inferno"].with_extremes(bad="#3060a0")   # holes: no measurement
    fig = Figure(figsize=(11, 4.2), dpi=110)
    axes = fig.subplots(1, 2, gridspec_kw={"width_ratios": [1.6, 1]})
    axes[0].imshow(rate, cmap=cmap, vmin=0, vmax=vmax, interpolation="nearest")
    axes[0].add_patch(Rectangle((left, top), right - left, bottom - top, fill=False, color="cyan"))
    axes[0].set_title(f"{result.source.name}: normal change rate")
    image = axes[1].imshow(rate[top:bottom, left:right], cmap=cmap, vmin=0, vmax=vmax, interpolation="nearest")
    axes[1].contour(mask[top:bottom, left:right], levels=[0.5], colors="cyan", linewidths=0.6)
    axes[1].set_title("close-up, ripe berries outlined")
    for ax in axes:
        ax.set_xticks([])
        ax.set_yticks([])
    fig.colorbar(image, ax=axes, fraction=0.025, label="N = min(e) / Σe  (blue: no depth)")
    fig.savefig(path)
    return Path(path)


def write_distance_csv(results: Sequence[SourceShapes], path: str | Path,
                       edges: Sequence[float] = DISTANCE_BANDS) -> Path:
    """by_distance.csv: one row per source and distance band (distance_rows), distances in metres."""
    path = Path(path)
    with path.open("w", newline="") as f:
        writer = csv.writer(f)
        writer.writerow(["source", "near_m", "far_m", "common_berries", "roundness_ratio", "smallest_radius_ratio"])
        for row in distance_rows(results, edges):
            writer.writerow([row["source"], f"{row['near']:g}", f"{row['far']:g}", row["common_berries"],
                             _csv_number(row["roundness_ratio"]), _csv_number(row["smallest_radius_ratio"])])
    return path


def write_report(results: Sequence[SourceShapes], out_dir: str | Path,
                 edges: Sequence[float] = DISTANCE_BANDS) -> list[Path]:
    """Write table.md (format_report), table.csv, by_distance.csv, spectral_profile.png and one
    normal_change_<n>.png per source into out_dir (created if missing); returns the paths written.
    edges: the distance bands' edges (m)."""
    out = Path(out_dir)
    if out.exists() and not out.is_dir():
        raise ValueError(f"--out {out} is a file; give a folder for the report")
    out.mkdir(parents=True, exist_ok=True)
    table = out / "table.md"
    table.write_text(format_report(results, edges))
    paths = [table, write_table_csv(results, out / "table.csv"),
             write_distance_csv(results, out / "by_distance.csv", edges),
             plot_spectra(results, out / "spectral_profile.png")]
    for i, r in enumerate(results):
        picture = plot_normal_change(r, out / f"normal_change_{i}_{_slug(r.source.name)}.png")
        if picture is not None:
            paths.append(picture)
    return paths


def _berry_ids(frame: RGBDFrame) -> np.ndarray:
    """Instance ids (H, W) of the frame's ripe berries, 0 elsewhere."""
    if frame.truth is None:
        return np.zeros(frame.depth.shape, np.int64)
    return np.where(frame.truth.labels == RIPE, frame.truth.instances, 0).astype(np.int64)


def _close_up(berries: np.ndarray, scale: float = 4.0, smallest: int = 64) -> tuple[int, int, int, int]:
    """(top, bottom, left, right) of a square around the largest berry, `scale` times its size."""
    ids, counts = np.unique(berries[berries > 0], return_counts=True)
    rows, cols = np.nonzero(berries == ids[np.argmax(counts)])
    centre_r, centre_c = (rows.min() + rows.max()) // 2, (cols.min() + cols.max()) // 2
    half = int(max(scale * max(np.ptp(rows), np.ptp(cols)), smallest)) // 2
    h, w = berries.shape
    return max(centre_r - half, 0), min(centre_r + half, h), max(centre_c - half, 0), min(centre_c + half, w)


def _slug(text: str) -> str:
    keep = "".join(c if c.isalnum() else "_" for c in text.split("://")[-1])
    return "_".join(p for p in keep.split("_") if p)[:40] or "source"
