import json

import cv2

from sensors.cli import main
from segmentation.dataset import from_frames
from segmentation.train import TrainConfig, train
from tests.segmentation.scenes import berry_scene

CAMERA = "emulated://paper?seed=3&row=3&depth=64x48&at=0.5"


def test_evaluate_prints_the_papers_columns_and_writes_pr_curve_overlays_and_json(tmp_path, capsys):
    ckpt = tmp_path / "m.pt"
    train(from_frames([berry_scene(64, 48, seed=i) for i in range(3)]),
          TrainConfig(epochs=1, width=0.0625, size=(64, 48), batch_size=3), ckpt, progress=False)
    code = main(["evaluate", "--model", str(ckpt), "--camera", CAMERA, "--frames", "2", "--step", "0.3",
                 "--pr-curve", str(tmp_path / "pr.png"), "--overlays", str(tmp_path / "ov"),
                 "--json", str(tmp_path / "m.json")])
    out = capsys.readouterr().out
    assert code == 0
    assert "Acc [%]" in out and "kappa" in out and "mean IoU" in out and "AUC" in out
    m = json.loads((tmp_path / "m.json").read_text())
    assert 0 <= m["accuracy"] <= 1 and m["frames"] == 2 and len(m["iou"]) == 2
    assert sum(map(sum, m["confusion"])) > 0
    # The same frames as the paper's evaluation code counts them: one cloud per frame.
    assert "as the paper's evaluation code counts (per frame, then the mean): Acc " in out
    assert m["paper_code"]["clouds"] == 2 and 0 <= m["paper_code"]["accuracy"] <= 1
    assert cv2.imread(str(tmp_path / "pr.png")) is not None
    assert len(list((tmp_path / "ov").glob("*_overlay.png"))) == 2


def test_evaluate_without_a_checkpoint_file_is_exit_2(tmp_path, capsys):
    assert main(["evaluate", "--model", str(tmp_path / "no.pt"), "--camera", CAMERA]) == 2
    assert "no checkpoint" in capsys.readouterr().err
