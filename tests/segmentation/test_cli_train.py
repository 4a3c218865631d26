import numpy as np
import torch

from sensors.cli import main
from segmentation import load_model, segment
from tests.segmentation.scenes import berry_scene

CAMERA = "emulated://paper?seed=3&row=3&depth=64x48&at=0.5"


def test_train_command_on_an_emulated_camera_writes_a_resumable_checkpoint(tmp_path, capsys):
    out = tmp_path / "m.pt"
    args = ["train", "--camera", CAMERA, "--frames", "3", "--step", "0.3", "--width", "0.0625",
            "--size", "64x48", "--epochs", "1", "--batch-size", "2", "--class-weight", "16", "--out", str(out)]
    assert main(args) == 0
    assert "wrote" in capsys.readouterr().out
    slim = tmp_path / "slim.pt"
    assert main(args[:-4] + ["--epochs", "2", "--out", str(out), "--resume", "--export", str(slim)]) == 0
    state = torch.load(out, weights_only=False)
    assert state["epoch"] == 2 and len(state["history"]) == 2
    assert state["train_config"]["size"] == (64, 48) and state["model_config"]["width"] == 0.0625
    assert state["train_config"]["class_weight"] == 16          # resumed without the flag: the checkpoint's
    # the shipping copy: no optimiser, half the weight bytes, same predictions to float16 precision
    assert slim.stat().st_size < out.stat().st_size / 2
    frame = berry_scene(64, 48, seed=5)
    _, p_full = segment(load_model(out), frame)
    _, p_slim = segment(load_model(slim), frame)
    assert np.abs(p_full - p_slim).max() < 0.02


def test_train_command_refuses_bad_usage_with_exit_2(tmp_path, capsys):
    assert main(["train", "--out", str(tmp_path / "m.pt")]) == 2
    assert "--recording FILE or --camera URI" in capsys.readouterr().err
    assert main(["train", "--recording", str(tmp_path / "none.mcap")]) == 2


def _recording(tmp_path):
    from tests.recordings.conftest import write_session
    path = tmp_path / "run.mcap"
    write_session(path, stops=4)
    return path


def test_train_keeps_an_existing_checkpoint_unless_resumed_or_overwritten(tmp_path, capsys):
    rec, out = _recording(tmp_path), tmp_path / "m.pt"
    base = ["train", "--recording", str(rec), "--name", "d435", "--width", "0.0625", "--size", "32x24",
            "--batch-size", "2", "--out", str(out)]
    assert main(base + ["--epochs", "1"]) == 0
    first = out.read_bytes()
    assert main(base + ["--epochs", "1"]) == 2
    assert "already exists; choose another name, or add --overwrite" in capsys.readouterr().err
    assert out.read_bytes() == first
    # --resume with model flags that differ from the checkpoint's is refused, naming each of them.
    assert main(base[:-6] + ["--width", "0.125", "--size", "48x32", "--decoder", "conv", "--resume",
                             "--epochs", "2", "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert "cannot resume" in err and "width 0.125 (checkpoint: 0.0625)" in err and "decoder 'conv'" in err
    assert out.read_bytes() == first
    # Leaving them out keeps the checkpoint's; --overwrite starts again.
    assert main(["train", "--recording", str(rec), "--name", "d435", "--resume", "--epochs", "2",
                 "--batch-size", "2", "--out", str(out)]) == 0
    assert torch.load(out, weights_only=True)["epoch"] == 2
    assert main(base + ["--epochs", "1", "--overwrite"]) == 0
    assert torch.load(out, weights_only=True)["epoch"] == 1


def test_sigterm_stops_training_between_whole_checkpoints(tmp_path):
    import os
    import signal
    import subprocess
    import sys
    import time
    from pathlib import Path

    from segmentation.checkpoint import load_checkpoint

    rec, out = _recording(tmp_path), tmp_path / "m.pt"
    root = Path(__file__).resolve().parents[2]
    child = subprocess.Popen([sys.executable, "-m", "sensors.cli", "train", "--recording", str(rec), "--name", "d435",
                              "--width", "0.0625", "--size", "32x24", "--batch-size", "1", "--epochs", "100000",
                              "--out", str(out)], cwd=root, env={**os.environ, "PYTHONPATH": str(root)},
                             stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    try:
        deadline = time.monotonic() + 120
        while not out.exists():
            assert child.poll() is None and time.monotonic() < deadline, "no checkpoint written"
            time.sleep(0.05)
        child.send_signal(signal.SIGTERM)
        _, stderr = child.communicate(timeout=60)
    finally:
        child.kill()                                  # never left running, whatever failed above
        child.wait()
    assert child.returncode == 143, stderr
    assert stderr.decode().strip().splitlines()[-1].startswith("berrysense train: stopped by SIGTERM; ")
    assert load_checkpoint(out)["epoch"] >= 1                        # whole, and loadable
    assert sorted(p.name for p in tmp_path.iterdir()) == ["m.pt", "run.mcap"]     # no temporary file left
