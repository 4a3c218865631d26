import dataclasses
import math

import numpy as np
import pytest
import torch

from tests.segmentation.scenes import berry_scene, render
from sensors.geometry import Intrinsics
from segmentation.dataset import (IGNORE, from_camera, from_frames, make_sample, resize_frame,
                                  rotate_about_z, split_by_stop, strawberry_target)


def test_targets_come_from_truth_labels():
    frame = berry_scene(64, 48, seed=3)
    labels = frame.truth.labels
    ripe = strawberry_target(frame)
    both = strawberry_target(frame, all_fruit=True)
    assert (ripe[labels == 1] == 1).all() and (ripe[labels == 2] == 0).all()
    assert (both[labels == 2] == 1).all()
    assert (ripe[frame.depth == 0] == IGNORE).all()
    assert set(np.unique(ripe)) <= {IGNORE, 0, 1}


def test_frames_without_labels_are_refused_with_a_reason():
    frame = dataclasses.replace(berry_scene(32, 24), truth=None)
    with pytest.raises(ValueError, match="no labels"):
        strawberry_target(frame)
    labelled = dataclasses.replace(frame, extras={"labels": np.ones((24, 32), np.uint8)})
    assert (strawberry_target(labelled)[frame.depth > 0] == 1).all()


def test_resize_keeps_geometry_and_labels_on_the_grid():
    frame = berry_scene(128, 96, seed=1)
    small = resize_frame(frame, 64, 48)
    assert small.depth.shape == small.truth.labels.shape == (48, 64)
    assert small.depth_intrinsics.width == 64
    # nearest neighbour: depth values are taken, never blended; the small pixel's ray is the ray through
    # the centre of the 2x2 block of big pixels it covers
    assert set(np.unique(small.depth)) <= set(np.unique(frame.depth))
    ray_small = small.depth_intrinsics.deproject(20, 10, 1.0)
    ray_big = frame.depth_intrinsics.deproject(40.5, 20.5, 1.0)
    assert np.allclose(ray_small, ray_big)
    s = make_sample(frame, size=(64, 48))
    assert s["cloud"].shape == (6, 48, 64) and s["target"].shape == (48, 64)


def test_sample_counts_the_strawberry_pixels_without_depth():
    frame = berry_scene(64, 48, seed=2)
    s = make_sample(frame)
    assert s["holes"] == 0 and (s["target"] == 1).any()
    # Take the depth off part of the fruit: those pixels leave the target and are counted as holes.
    fruit = s["target"] == 1
    ys, xs = np.nonzero(fruit)
    cut = np.zeros_like(fruit)
    cut[ys[: len(ys) // 2], xs[: len(xs) // 2]] = True
    holed = dataclasses.replace(frame, depth=np.where(cut, 0, frame.depth).astype(frame.depth.dtype))
    h = make_sample(holed)
    assert h["holes"] == int(cut.sum()) > 0
    assert (h["target"][cut] == IGNORE).all() and int((h["target"] == 1).sum()) == int(fruit.sum()) - h["holes"]


def test_rotation_about_z_turns_points_and_normals_and_keeps_zeros():
    s = make_sample(berry_scene(64, 48, seed=2))
    r = rotate_about_z(s["cloud"], math.pi / 2, "pts+norm")
    assert np.allclose(r[0], -s["cloud"][1]) and np.allclose(r[1], s["cloud"][0])
    assert np.allclose(r[3], -s["cloud"][4]) and np.allclose(r[2], s["cloud"][2])
    assert (r[:, ~s["valid"]] == 0).all()
    assert np.allclose(np.linalg.norm(r[3:6], axis=0), np.linalg.norm(s["cloud"][3:6], axis=0), atol=1e-6)


def test_class_weights_from_the_strawberry_fraction_and_split_by_stop():
    frames = [berry_scene(48, 36, seed=i) for i in range(5)]
    data = from_frames(frames + frames[:2], stops=[0, 1, 2, 3, 4, 0, 1])
    p = data.strawberry_fraction()
    assert 0 < p < 0.5
    w = data.class_weights()
    assert w[0] == 1 and w[1] == pytest.approx((1 - p) / p)
    train, test = split_by_stop(data)
    assert sorted(set(train.stops)) == [0, 1, 2, 3] and test.stops == [4]
    assert len(train) == 6 and not test.augment
    cloud, target = train[0]
    assert cloud.dtype == torch.float32 and target.dtype == torch.int64


def test_no_fruit_at_all_is_an_error_not_a_division_by_zero():
    intr = Intrinsics.from_fov(32, 24, 60)
    data = from_frames([render(intr, planes=[((0, 0, 1), (0, 0, -1), 6, (1, 1, 1), None)])])
    with pytest.raises(ValueError, match="no strawberry points"):
        data.class_weights()


def test_augmentation_is_reproducible_per_epoch():
    data = from_frames([berry_scene(48, 36, seed=0)], augment=True)
    a, _ = data[0]
    b, _ = data[0]
    data.set_epoch(1)
    c, _ = data[0]
    assert torch.equal(a, b) and not torch.equal(a, c)


def test_samples_straight_from_a_depth_camera(scene_camera):
    cam = scene_camera(count=3, width=48, height=36)
    data = from_camera(cam, 3, progress=False)
    assert len(data) == 3 and data.stops == [0, 1, 2] and not cam.running
