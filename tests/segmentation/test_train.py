import os
import socket

import numpy as np
import pytest
import torch
import torch.multiprocessing as mp

from tests.segmentation.scenes import berry_scene
from segmentation.dataset import from_frames, split_by_stop
from segmentation.inference import load_model
from segmentation.train import TrainConfig, loss_weights, pick_device, predict_dataset, train

CONFIG = dict(width=0.125, size=None, batch_size=4, lr=2e-3)


@pytest.fixture(scope="module")
def split():
    frames = [berry_scene(96, 72, seed=i, number=i) for i in range(15)]
    return split_by_stop(from_frames(frames, augment=True))


def test_short_cpu_training_lowers_the_loss_and_beats_all_background(split, tmp_path):
    train_set, test_set = split
    out = tmp_path / "m.pt"
    history = train(train_set, TrainConfig(epochs=12, **CONFIG), out, test_set=test_set, progress=False)
    assert len(history) == 12
    assert history[-1]["loss"] < 0.5 * history[0]["loss"]
    # the all-background prediction has kappa 0 (and is what an untrained, biased net gives)
    assert history[-1]["kappa"] > 0.1
    assert history[-1]["auc"] > 2 * test_set.strawberry_fraction()   # better than chance precision
    model = load_model(out)
    assert model.meta["features"] == "pts+norm" and model.meta["epoch"] == 12
    assert model.config["width"] == 0.125 and not model.training


def test_training_resumes_from_its_checkpoint(split, tmp_path):
    train_set, _ = split
    out = tmp_path / "m.pt"
    first = train(train_set, TrainConfig(epochs=2, **CONFIG), out, progress=False)
    again = train(train_set, TrainConfig(epochs=3, **CONFIG), out, resume=True, progress=False)
    assert len(again) == 3 and again[:2] == first
    state = torch.load(out, weights_only=False)
    assert state["epoch"] == 3 and state["optimizer"] is not None
    assert state["train_config"]["features"] == "pts+norm" and state["kind"] == "cnn3d"


def test_the_strawberry_weight_is_the_fractions_unless_given_and_leans_the_model_its_way(split, tmp_path):
    train_set, test_set = split
    assert torch.equal(loss_weights(train_set, TrainConfig(**CONFIG)), train_set.class_weights())
    assert loss_weights(train_set, TrainConfig(class_weight=16, **CONFIG)).tolist() == [1.0, 16.0]
    marked = {}
    for weight in (1.0, 100.0):
        out = tmp_path / f"w{weight:g}.pt"
        train(train_set, TrainConfig(epochs=4, class_weight=weight, **CONFIG), out, progress=False)
        _, prob, valid = predict_dataset(load_model(out), test_set, pick_device("cpu"))
        marked[weight] = float((prob[valid] > 0.5).mean())
    assert marked[100.0] > marked[1.0]          # a heavier strawberry loss marks more points strawberry
    for bad in (-1.0, float("nan"), True):
        with pytest.raises(ValueError, match="class_weight"):
            TrainConfig(class_weight=bad)


def test_features_must_match_the_dataset(split, tmp_path):
    with pytest.raises(ValueError, match="features"):
        train(split[0], TrainConfig(epochs=1, features="pts", **CONFIG), tmp_path / "m.pt", progress=False)


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _worker(rank: int, world: int, port: int, folder: str) -> None:
    # What torchrun sets; train() itself is the same call as on one process.
    os.environ.update(RANK=str(rank), WORLD_SIZE=str(world), LOCAL_RANK=str(rank),
                      MASTER_ADDR="127.0.0.1", MASTER_PORT=str(port))
    torch.set_num_threads(1)
    frames = [berry_scene(48, 36, seed=i, number=i) for i in range(6)]
    data = from_frames(frames)
    history = train(data, TrainConfig(epochs=2, width=0.0625, size=None, batch_size=1, device="cpu"),
                    os.path.join(folder, "ddp.pt"), progress=False)
    torch.save(dict(history=history, weights=torch.load(os.path.join(folder, "ddp.pt"), weights_only=False)
                    ["state_dict"] if rank == 0 else None), os.path.join(folder, f"rank{rank}.pt"))
    import torch.distributed as dist
    dist.destroy_process_group()


def test_data_parallel_training_with_two_cpu_processes(tmp_path):
    # fork: the workers inherit the imported modules instead of importing torch again (seconds each)
    mp.start_processes(_worker, args=(2, _free_port(), str(tmp_path)), nprocs=2, join=True,
                       start_method="fork")
    r0 = torch.load(tmp_path / "rank0.pt", weights_only=False)
    r1 = torch.load(tmp_path / "rank1.pt", weights_only=False)
    # each rank trained on its own half of the 6 samples; the reported loss is the all-reduced mean
    assert [h["batches"] for h in r0["history"]] == [h["batches"] for h in r1["history"]] == [3, 3]
    assert [h["loss"] for h in r0["history"]] == pytest.approx([h["loss"] for h in r1["history"]])
    assert np.isfinite([h["loss"] for h in r0["history"]]).all()
    assert (tmp_path / "ddp.pt").exists() and not (tmp_path / "ddp.pt.tmp").exists()
    assert "encoder.0.0.0.weight" in r0["weights"]
