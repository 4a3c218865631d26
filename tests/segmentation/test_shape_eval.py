"""The shape evaluation end to end on the emulated farm: truth, a noisy sensor, a recording of it."""
import csv

import numpy as np
import pytest

from recordings import SessionWriter
from segmentation.shape import BerryShape, BerryView, OutlierFilter
from segmentation.shape_eval import (PAPER, ShapeSource, SourceShapes, describe_view, distance_bands, distance_rows,
                                     evaluate_shape, format_report, format_table, paper_counterpart, parse_source,
                                     source_frames, stop_positions, table_rows, write_report)
from sensors.cli import main

CAMERA = "emulated://paper?row=4&depth=436x265"          # a short row, half the paper's resolution
POSITIONS = [1.0, 2.0]
CLEAN = OutlierFilter(min_points=30)


@pytest.fixture(scope="module")
def results():
    return evaluate_shape(["truth:" + CAMERA, CAMERA + "&reflectance=0"], POSITIONS, seed=0, params=CLEAN,
                          progress=False)


def test_truth_is_rounder_than_a_noisy_sensor(results):
    truth, noisy = results
    assert truth.frames == noisy.frames == len(POSITIONS)
    assert len(truth.berries) >= 5 and len(noisy.berries) >= 5
    t_mean, t_sd = truth.roundness
    n_mean, _ = noisy.roundness
    # Noise-free renders of irregular berries, measured against the grown ellipsoid: near the 0.80 the
    # paper found on high-quality scans of real berries.
    assert 0.65 < t_mean < 0.92 and t_sd < 0.15
    assert n_mean < t_mean - 0.04                               # σ = 5 mm of range noise shows (0.07 here)
    for r in results:
        np.testing.assert_allclose(np.linalg.norm(r.radii), 1.0, atol=0.02)
        assert np.all(np.diff(r.radii) >= 0)
        mean, _ = r.spectrum
        assert mean.shape == (11,)
    assert noisy.spectrum[0][5:].sum() > 3 * truth.spectrum[0][5:].sum()   # noise lives in high degrees


def test_table_puts_the_papers_figures_beside_ours(results):
    rows = table_rows(results)
    assert [r["paper_row"] for r in rows] == ["scans", "simu - reflectance"]
    assert rows[0]["paper_roundness_mean"] == PAPER["scans"][0]
    assert rows[1]["berries"] == len(results[1].berries)
    text = format_table(results)
    assert f"{results[0].roundness[0]:.2f} ± {results[0].roundness[1]:.2f}" in text
    assert "0.52 ± 0.07" in text
    # Ratios to the simulated sensor without reflectance, on the berries both measured.
    truth, noisy = results
    assert rows[1]["roundness_ratio"] == pytest.approx(1.0) and rows[1]["common_berries"] == len(noisy.berries)
    shared = set(truth.keys) & set(noisy.keys)
    assert rows[0]["common_berries"] == len(shared) > 0
    mean = lambda r, f: np.mean([f(b) for k, b in zip(r.keys, r.berries) if k in shared])   # noqa: E731
    assert rows[0]["roundness_ratio"] == pytest.approx(mean(truth, lambda b: b.roundness)
                                                       / mean(noisy, lambda b: b.roundness))
    assert rows[0]["smallest_radius_ratio"] == pytest.approx(mean(truth, lambda b: b.radii[0])
                                                             / mean(noisy, lambda b: b.radii[0]))
    assert rows[0]["along_view_ratio"] == pytest.approx(mean(truth, lambda b: b.along)
                                                        / mean(noisy, lambda b: b.along))
    assert all(b.radii[0] - 1e-9 <= b.along <= b.radii[2] + 1e-9 for r in results for b in r.berries)
    assert rows[0]["paper_roundness_ratio"] == pytest.approx(0.80 / 0.52)
    assert f"×{rows[0]['roundness_ratio']:.2f}" in text and "×1.54" in text
    assert "×r_view" in text and f"×{rows[0]['along_view_ratio']:.2f}" in text


def test_as_seen_the_instrument_measures_a_cap_that_noise_thickens(results):
    """The ellipsoid of a view as it is seen is a cap's, much flatter than the whole berry, and σ = 5 mm
    of noise grows it across the berry's depth, where the completed view keeps the smallest radius near
    the truth's."""
    seen = evaluate_shape(["truth:" + CAMERA, CAMERA + "&reflectance=0"], POSITIONS, seed=0, params=CLEAN,
                          progress=False, instrument="as-seen")
    small = lambda r: np.mean([b.radii[0] for b in r.berries])    # noqa: E731
    (truth, noisy), (cap, noisy_cap) = results, seen
    assert [r.instrument for r in seen] == ["as-seen"] * 2 and truth.instrument == "completed"
    assert cap.keys == truth.keys and noisy_cap.keys == noisy.keys          # the same berries, measured otherwise
    assert small(cap) < small(truth) - 0.08                                  # a cap, not the whole berry
    assert small(noisy_cap) > small(cap) + 0.08                              # the noise thickens it ...
    assert abs(small(noisy) - small(truth)) < 0.05                           # ... where completing it does not
    assert "Instrument: as seen" in format_table(seen) and "Instrument" not in format_table(results)
    assert table_rows(seen)[0]["instrument"] == "as-seen"
    with pytest.raises(ValueError, match="completed, as-seen"):
        evaluate_shape(["truth"], POSITIONS, instrument="raw", progress=False)
    with pytest.raises(ValueError, match="completed, as-seen"):
        describe_view(BerryView(np.zeros((20, 3)), np.zeros((20, 3)), 0.0), "raw")
    with pytest.raises(ValueError, match="complete scans"):       # fitted whole either way: no second reading
        evaluate_shape(["truth"], POSITIONS, half=False, instrument="as-seen", progress=False)


def _shapes(name, uri, berries):
    """A SourceShapes of berries given as {(stop, id): (distance m, roundness, smallest radius)}."""
    out = SourceShapes(ShapeSource(name, uri))
    for key, (distance, r, small) in berries.items():
        out.keys.append(key)
        out.berries.append(BerryShape(r, np.array([small, 0.5, 0.7]), np.zeros(3), 100, distance))
    return out


def test_ratios_by_distance_split_the_berries_by_the_references_distance():
    ref = _shapes("paper", "emulated://paper?reflectance=0",
                  {(0, 1): (0.45, 0.8, 0.4), (0, 2): (0.47, 0.6, 0.4), (1, 3): (0.78, 0.7, 0.5)})
    # The sensor's own distances differ (it blends a berry into the leaves behind): the band is the reference's.
    stereo = _shapes("d435", "emulated://d435", {(0, 1): (0.52, 0.4, 0.2), (0, 2): (0.70, 0.6, 0.3),
                                                 (1, 3): (0.79, 0.35, 0.1), (2, 4): (0.4, 0.1, 0.1)})
    near = stereo.relative_to(ref, (0.3, 0.6))
    assert near == pytest.approx(((0.4 + 0.6) / (0.8 + 0.6), 0.25 / 0.4, 2))
    assert stereo.relative_to(ref, (0.6, 0.9)) == pytest.approx((0.5, 0.2, 1))
    assert stereo.relative_to(ref)[2] == 3 and np.isnan(stereo.relative_to(ref, (0.9, 1.2))[0])
    undated = _shapes("paper", "emulated://paper?reflectance=0", {(0, 1): (float("nan"), 0.8, 0.4)})
    assert stereo.relative_to(undated)[2] == 1                # a berry of unknown distance still counts
    rows = distance_rows([ref, stereo], edges=(0.3, 0.6, 0.9))
    assert [(r["source"], r["near"], r["far"], r["common_berries"]) for r in rows] == [
        ("paper", 0.3, 0.6, 2), ("d435", 0.3, 0.6, 2), ("paper", 0.6, 0.9, 1), ("d435", 0.6, 0.9, 1)]
    text = format_report([ref, stereo], edges=(0.3, 0.6, 0.9))
    assert text.startswith(format_table([ref, stereo]))
    assert "0.3–0.6 m: berries, ×R / ×r₁" in text and "| d435 | 2, ×0.71 / ×0.62 | 1, ×0.50 / ×0.20 |" in text
    assert "< 0.3 m" not in text                           # bands without reference berries are left out
    assert distance_rows([stereo]) == [] and format_report([stereo]) == format_table([stereo])


def test_distance_bands_cover_every_distance_and_refuse_bad_edges():
    assert distance_bands((0.3, 0.6)) == [(0.0, 0.3), (0.3, 0.6), (0.6, float("inf"))]
    for edges in ((0.6, 0.3), (0.3, 0.3), (0.0, 0.5), (float("nan"),), (0.3, float("inf"))):
        with pytest.raises(ValueError, match="each larger"):
            distance_bands(edges)


def test_report_writes_table_and_pictures(results, tmp_path):
    paths = write_report(results, tmp_path / "report")
    names = sorted(p.name for p in paths)
    assert {"table.md", "table.csv", "by_distance.csv", "spectral_profile.png"} <= set(names)
    pictures = [p for p in paths if p.name.startswith("normal_change_")]
    assert len(pictures) == 2
    for p in paths:
        assert p.stat().st_size > 0
    assert (tmp_path / "report" / "spectral_profile.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert len((tmp_path / "report" / "table.csv").read_text().splitlines()) == 3
    with (tmp_path / "report" / "table.csv").open() as f:
        along = [float(row["along_view_ratio"]) for row in csv.DictReader(f)]
    assert along[1] == pytest.approx(1.0) and along[0] == pytest.approx(table_rows(results)[0]["along_view_ratio"],
                                                                          abs=1e-4)
    by_distance = (tmp_path / "report" / "by_distance.csv").read_text().splitlines()
    assert by_distance[0].startswith("source,near_m,far_m") and len(by_distance) == 1 + len(distance_rows(results))
    assert len(by_distance) >= 3                            # both sources in at least one band
    (tmp_path / "file").write_text("x")
    with pytest.raises(ValueError, match="is a file"):
        write_report(results, tmp_path / "file")


def test_a_recording_gives_the_same_shapes_as_the_live_camera(results, tmp_path):
    source = parse_source(CAMERA + "&reflectance=0", seed=0)
    path = tmp_path / "run.mcap"
    with SessionWriter(path) as writer:
        for index, (position, frame) in enumerate(zip(POSITIONS, source_frames(source, POSITIONS))):
            if index == 0:
                writer.add_camera("paper", frame.device)
            writer.write_stop(index, position, float(index), {"paper": frame})
    replayed, = evaluate_shape([f"replay://{path}?camera=paper"], [0.0] * 5, params=CLEAN, progress=False)
    assert replayed.frames == len(POSITIONS)                    # the recording ends after its stops
    assert replayed.paper in ("simu w/ reflectance", "simu - reflectance")   # by the device model
    np.testing.assert_allclose(sorted(b.roundness for b in replayed.berries),
                               sorted(b.roundness for b in results[1].berries), atol=1e-9)


def test_sources_and_their_counterparts_in_the_paper():
    assert parse_source("truth", seed=3).uri == "emulated://paper?reflectance=0&seed=3"
    truth = parse_source("truth:emulated://d435?seed=1", seed=3)
    assert truth.truth and truth.uri == "emulated://d435?seed=1"
    assert parse_source("emulated://dcam710", seed=2).uri == "emulated://dcam710?seed=2"
    assert parse_source("replay://run.mcap?camera=d435", seed=2).uri == "replay://run.mcap?camera=d435"
    assert paper_counterpart(truth) == "scans"
    assert paper_counterpart(parse_source("emulated://paper?reflectance=0")) == "simu - reflectance"
    assert paper_counterpart(parse_source("emulated://paper")) == "simu w/ reflectance"
    assert paper_counterpart(parse_source("emulated://dcam710")) == "ToF"
    assert paper_counterpart(parse_source("replay://x.mcap?camera=cam"), model="D435") == "stereo"
    assert paper_counterpart(parse_source("replay://x.mcap?camera=cam"), model="other") is None
    with pytest.raises(ValueError, match="truth:"):
        parse_source("truth:")
    with pytest.raises(ValueError, match="malformed"):
        parse_source("no-scheme")
    assert stop_positions(1.0, 0.2, 3) == [1.0, 1.2, 1.4]
    with pytest.raises(ValueError, match="--stops"):
        stop_positions(1.0, 0.2, 0)
    with pytest.raises(ValueError, match="--step"):
        stop_positions(1.0, 0.0, 3)


def test_command_prints_the_table_and_writes_the_report(tmp_path, capsys):
    out = tmp_path / "shape"
    code = main(["evaluate-shape", "--camera", "truth:" + CAMERA, "--stops", "1", "--start", "2.0",
                 "--min-points", "30", "--out", str(out), "--quiet"])
    printed = capsys.readouterr().out
    assert code == 0
    assert "| truth:" in printed and "scans | 0.80 ± 0.02" in printed
    assert (out / "table.md").read_text() in printed
    assert main(["evaluate-shape", "--camera", "emulated://nosuch", "--stops", "1", "--out", str(out), "--overwrite"]) == 2
    assert "unknown emulated camera" in capsys.readouterr().err
    assert main(["evaluate-shape", "--camera", CAMERA, "--stops", "0", "--out", str(out)]) == 2
    assert main(["evaluate-shape", "--camera", CAMERA, "--max-occluded", "2", "--out", str(out)]) == 2
    assert "--max-occluded" in capsys.readouterr().err
    assert main(["evaluate-shape", "--camera", CAMERA, "--distance-bands", "0.6", "0.3", "--out", str(out)]) == 2
    assert "each larger than the one before" in capsys.readouterr().err
    assert main(["evaluate-shape", "--out", str(out)]) == 2
    assert "--camera" in capsys.readouterr().err
    assert main(["evaluate-shape", "--camera", CAMERA, "--instrument", "raw", "--out", str(out)]) == 2
    assert "as-seen" in capsys.readouterr().err
    assert main(["evaluate-shape", "--camera", CAMERA, "--instrument", "as-seen", "--full-scans",
                 "--out", str(out)]) == 2
    assert "complete scans" in capsys.readouterr().err
    assert main(["evaluate-shape", "--camera", "truth:" + CAMERA, "--stops", "1", "--start", "2.0",
                 "--min-points", "30", "--instrument", "as-seen", "--out", str(out), "--overwrite", "--quiet"]) == 0
    assert "Instrument: as seen" in capsys.readouterr().out
    with (out / "table.csv").open() as f:
        assert [row["instrument"] for row in csv.DictReader(f)] == ["as-seen"]


def test_command_takes_its_sources_from_a_run_config(tmp_path, capsys):
    config = tmp_path / "shape.toml"
    config.write_text(f'camera = ["truth:{CAMERA}"]\nstops = 1\nstart = 2.0\nmin-points = 30\n'
                      f'quiet = true\nout = "{tmp_path / "report"}"\n')
    assert main(["evaluate-shape", "--config", str(config)]) == 0
    assert "| truth:" in capsys.readouterr().out
    assert (tmp_path / "report" / "table.csv").is_file()


def test_calibrated_emulators_keep_the_papers_ordering_of_shape_quality():
    """Truth near the paper's scans (0.80) and rounder than every sensor; the paper's simulation with
    reflectance flatter and less round than without, on the same berries; the ToF camera alike the
    simulation without reflectance, as the paper's 0.52 and 0.51 are."""
    truth, paper, reflective, tof, stereo = evaluate_shape(
        ["truth", "emulated://paper?reflectance=0", "emulated://paper?reflectance=1", "emulated://dcam710?color=off",
         "emulated://d435?color=off"], [1.0, 1.6], seed=0, progress=False)
    for r in (truth, paper, reflective, tof, stereo):
        assert len(r.berries) >= 8
    t, p, f, s = (r.roundness[0] for r in (truth, paper, tof, stereo))
    assert 0.70 < t < 0.90
    assert p < t - 0.03 and f < t - 0.03 and s < t - 0.07      # 0.07, 0.07 and 0.14 below truth here
    assert s < f - 0.03                                         # stereo flattens more than ToF (0.07 here)
    rounder, flatter, _ = reflective.relative_to(paper)
    assert rounder < 1.0 and flatter < 1.0
    ratio, _, common = tof.relative_to(paper)
    assert common >= 5 and abs(ratio - 1.0) < 0.10
