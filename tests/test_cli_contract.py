"""The command-line contract, tried as a hostile or careless user would: every subcommand against every
class of bad input exits 2 (bad input) or 1 (runtime fault) with one line on stderr and no traceback,
leaves every input file byte for byte as it was, and leaves no temporary file behind.

The classes (see issue 14): an output that is an input; an existing output without --overwrite; outputs
into an unwritable place, onto a folder, a FIFO or a device; a full disk; checkpoints that are text,
random bytes, cut short or a pickle of the wrong thing; an unknown device; config values of the wrong
type or unknown keys; NaN, infinite, negative and out-of-range numbers in flags and URIs; options given
twice; a camera name the recording does not hold; input files that are FIFOs or folders.
"""
from __future__ import annotations

import argparse
import hashlib
import os
import resource
import signal
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import torch

from recordings import SessionWriter
from segmentation.checkpoint import save_checkpoint
from segmentation.cnn3d import CNN3D
from segmentation.train import TrainConfig
from sensors.cli import main
from tests.recordings.conftest import STEREO, TOF, make_frame

CAM = "emulated://paper?depth=32x24"
GRBL = "emulated://grbl?row=0.4&time_scale=50&homing=0"


def _recording(path: Path, run_id: str, stops: int = 3) -> None:
    facts = {"row_length": 0.4, "step": 0.2, "start": 0.0, "run_id": run_id, "first_stop": 0, "part": 1,
             "stop_count": 3}
    with SessionWriter(path, session=facts) as w:
        w.add_camera("d435", STEREO)
        w.add_camera("dcam710", TOF)
        for i in range(stops):
            w.write_stop(i, 0.2 * i, 100.0 + i, {"d435": make_frame(i), "dcam710": None if i == 1 else
                                               make_frame(10 + i, TOF, truth=False)},
                         status="partial" if i == 1 else "complete", reason="dcam710 timed out" if i == 1 else "")


@pytest.fixture(scope="module")
def w(tmp_path_factory) -> argparse.Namespace:
    """Every input a hostile session needs, made once: recordings, checkpoints good and bad, config files,
    a FIFO, links to a recording, a folder holding files."""
    d = tmp_path_factory.mktemp("contract")
    f = argparse.Namespace(dir=d)
    f.rec, f.other_run = d / "run.mcap", d / "other.mcap"
    _recording(f.rec, "run-a")
    _recording(f.other_run, "run-b")
    f.hardlink, f.symlink = d / "hard.mcap", d / "soft.mcap"
    os.link(f.rec, f.hardlink)
    os.symlink(f.rec, f.symlink)
    f.ckpt = d / "model.pt"
    save_checkpoint(f.ckpt, CNN3D(6, 2, width=0.0625), TrainConfig(width=0.0625, size=(32, 24)), 1, [])
    data = f.ckpt.read_bytes()
    for name, content in (("text.pt", b"this is a note, not weights\n"),
                          ("random.pt", np.random.default_rng(0).bytes(4096)),
                          ("cut.pt", data[:len(data) // 2])):
        (d / name).write_bytes(content)
    torch.save([1, 2, 3], d / "list.pt")                                   # a pickle of the wrong thing
    torch.save({"kind": "cnn3d", "model_config": argparse.Namespace(x=1)}, d / "object.pt")   # a Python object
    torch.save({"kind": "cnn3d", "model_config": {"in_channels": 6, "num_classes": 2, "width": 0.0625},
                "state_dict": {"w": torch.zeros(2)}, "epoch": 1, "history": []}, d / "wrongshape.pt")
    f.fifo = d / "fifo"
    os.mkfifo(f.fifo)
    f.full = d / "full"
    f.full.mkdir()
    (f.full / "keep.txt").write_text("a file the user had")
    f.existing = d / "existing.json"
    f.existing.write_text("{}")
    f.existing_png = d / "existing.png"
    f.existing_png.write_bytes(b"png")
    f.pt_existing = d / "existing.pt"
    f.pt_existing.write_bytes(data)
    return f


def _config(w, name: str, text: str) -> str:
    path = w.dir / name
    path.write_text(text)
    return str(path)


def cases(w) -> list[tuple[str, list[str], int]]:
    """(class, argv, exit status) for every instance tried."""
    r, d = str(w.rec), w.dir
    replay = f"replay://{r}?camera=d435"
    t = lambda name: str(d / name)          # noqa: E731 - a fresh output path
    bad_ckpts = [str(d / n) for n in ("text.pt", "random.pt", "cut.pt", "list.pt", "object.pt", "wrongshape.pt")]
    out = []
    add = lambda cls, code, *argvs: out.extend((cls, list(a), code) for a in argvs)   # noqa: E731

    add("output is an input", 2,
        ["recover", r, r], ["recover", r, str(w.hardlink), "--overwrite"], ["recover", r, str(w.symlink), "--overwrite"],
        ["recover", str(w.hardlink), r, "--overwrite"],
        ["export", r, "--stop", "0", "--out", r],
        ["capture", "--camera", replay, "--platform", GRBL, "--out", r, "--overwrite"],
        ["capture", "--camera", "emulated://paper", "--platform", GRBL, "--resume", r, "--out", r, "--overwrite"],
        ["capture", "--camera", "emulated://paper", "--platform", GRBL, "--resume", r, "--out", str(w.hardlink),
         "--overwrite"],
        ["train", "--recording", r, "--out", r, "--overwrite"], ["train", "--recording", r, "--export", r, "--overwrite"],
        ["train", "--camera", replay, "--out", str(w.symlink), "--overwrite"],
        ["train", "--recording", r, "--out", str(w.pt_existing), "--export", str(w.pt_existing), "--overwrite"],
        ["evaluate", "--model", str(w.ckpt), "--recording", r, "--json", r, "--overwrite"],
        ["evaluate", "--model", str(w.ckpt), "--recording", r, "--pr-curve", str(w.hardlink), "--overwrite"],
        ["evaluate", "--model", str(w.ckpt), "--recording", r, "--json", str(w.ckpt), "--overwrite"],
        ["segment", "--camera", replay, "--model", str(w.ckpt), "--record", r, "--overwrite", "--out", t("s1")],
        ["segment", "--camera", replay, "--model", str(w.ckpt), "--record", str(w.ckpt), "--overwrite",
         "--out", t("s2")],
        ["evaluate-shape", "--camera", replay, "--out", r],
        ["render", "--camera", CAM, "--out", r])
    add("existing output kept", 2,
        ["recover", r, str(w.existing)], ["train", "--camera", CAM, "--out", str(w.pt_existing)],
        ["train", "--camera", CAM, "--out", t("new.pt"), "--export", str(w.pt_existing)],
        ["capture", "--camera", CAM, "--platform", GRBL, "--out", str(w.existing)],
        ["segment", "--camera", CAM, "--record", str(w.existing), "--out", t("s3")],
        ["segment", "--camera", CAM, "--out", str(w.full)],
        ["export", r, "--stop", "0", "--out", str(w.full)], ["render", "--camera", CAM, "--out", str(w.full)],
        ["evaluate", "--camera", CAM, "--json", str(w.existing)],
        ["evaluate", "--camera", CAM, "--pr-curve", str(w.existing_png)],
        ["evaluate", "--camera", CAM, "--overlays", str(w.full)],
        ["evaluate", "--paper-table", "--out", str(w.full)],
        ["evaluate-shape", "--camera", CAM, "--out", str(w.full)])
    add("unwritable place, folder, FIFO or device as output", 2,
        ["recover", r, "/proc/berrysense.mcap"], ["recover", r, str(w.full), "--overwrite"],
        ["recover", r, str(w.fifo), "--overwrite"], ["recover", r, "/dev/null", "--overwrite"],
        ["capture", "--camera", CAM, "--platform", GRBL, "--out", str(w.fifo), "--overwrite"],
        ["capture", "--camera", CAM, "--platform", GRBL, "--out", str(w.full), "--overwrite"],
        ["capture", "--camera", CAM, "--platform", GRBL, "--out", "/proc/x/run.mcap"],
        ["export", r, "--stop", "0", "--out", str(w.fifo)], ["export", r, "--stop", "0", "--out", "/proc/pics"],
        ["train", "--camera", CAM, "--out", str(w.fifo), "--overwrite"], ["train", "--camera", CAM, "--out", str(w.full)],
        ["evaluate", "--camera", CAM, "--json", str(w.fifo), "--overwrite"],
        ["evaluate", "--camera", CAM, "--json", "/proc/m.json"],
        ["segment", "--camera", CAM, "--record", str(w.fifo), "--overwrite", "--out", t("s4")],
        ["segment", "--camera", CAM, "--out", str(w.existing)],
        ["render", "--camera", CAM, "--out", "/proc/render"], ["evaluate-shape", "--camera", CAM, "--out", str(w.fifo)])
    add("bad checkpoint", 2,
        *[["evaluate", "--model", c, "--camera", CAM] for c in bad_ckpts],
        *[["segment", "--model", c, "--camera", CAM, "--out", t(f"s-{Path(c).stem}")] for c in bad_ckpts],
        *[["train", "--camera", CAM, "--resume", "--out", c] for c in bad_ckpts],
        ["evaluate", "--model", str(w.fifo), "--camera", CAM], ["evaluate", "--model", str(w.full), "--camera", CAM])
    add("unknown device", 2,
        ["train", "--camera", CAM, "--device", "tpu", "--out", t("d.pt")],
        ["train", "--camera", CAM, "--device", "cuda:7", "--out", t("d.pt")],
        ["evaluate", "--paper-table", "--device", "gpu0", "--out", t("pt1")])
    add("config values of the wrong type", 2,
        ["capture", "--config", _config(w, "c1.toml", 'step = "0.2"\n')],
        ["capture", "--config", _config(w, "c2.toml", "row-length = true\n")],
        ["capture", "--config", _config(w, "c3.toml", "camera = 5\n")],
        ["capture", "--config", _config(w, "c4.yaml", "retries: 1.5\n")],
        ["capture", "--config", _config(w, "c5.toml", "emulated = \"yes\"\n")],
        ["capture", "--config", _config(w, "c6.toml", "speeed = 1\n")],
        ["capture", "--config", _config(w, "c7.toml", "[platform]\nuri = 1\n")],
        ["train", "--config", _config(w, "t1.toml", 'epochs = "ten"\n')],
        ["train", "--config", _config(w, "t2.toml", "size = [160, 120]\n")],
        ["train", "--config", _config(w, "t3.toml", 'model = "resnet"\n')],
        ["evaluate", "--config", _config(w, "e1.toml", "threshold = 2\n")],
        ["export", r, "--config", _config(w, "x1.toml", "stop = 1.5\nout = 'o'\n")],
        ["info", "--config", _config(w, "i1.toml", "file = 5\n")],
        ["recover", "--config", _config(w, "r1.toml", f"source = '{r}'\n")],
        ["segment", "--config", _config(w, "g1.yaml", "frames: -3\ncamera: emulated://paper\n")],
        ["render", "--config", _config(w, "n1.toml", "at = nan\n")],
        ["render", "--config", str(w.fifo)], ["render", "--config", str(w.full)],
        ["render", "--config", _config(w, "n2.toml", "at = = 1\n")])
    add("NaN, infinite, negative or out-of-range number", 2,
        *[["render", "--camera", f"emulated://paper?{q}", "--out", t(f"n-{i}")] for i, q in enumerate(
            ("at=nan", "at=-1", "at=inf", "at=50", "seed=-1", "row=-2", "sun=nan", "drop=nan", "drop=1",
             "timeout_at=-3", "disconnect_after=-1", "noise=nan", "seed=1_000", "seed=0x10", "at=1e999"))],
        *[["capture", "--camera", CAM, "--platform", f"emulated://grbl?{q}", "--out", t(f"g-{i}.mcap")]
          for i, q in enumerate(("alarm_at=nan", "alarm_at=-1", "stall_at=inf", "unplug_at=99", "row=nan",
                                 "time_scale=0", "garbage=nan", "at=-0.5", "baud=-9600", "timeout=inf"))],
        ["render", "--at", "nan"], ["render", "--at", "-1"], ["render", "--seed", "-4"],
        ["capture", "--emulated", "--row-length", "inf"], ["capture", "--emulated", "--row-length", "0"],
        ["capture", "--emulated", "--step", "-0.2"], ["capture", "--emulated", "--speed", "nan"],
        ["capture", "--emulated", "--retries", "-1"], ["capture", "--emulated", "--start", "nan"],
        ["capture", "--emulated", "--time-scale", "0"], ["capture", "--emulated", "--settle", "-1"],
        ["view", "--camera", CAM, "--frames", "0"], ["view", "--camera", CAM, "--capture-timeout", "nan"],
        ["view", "--camera", CAM, "--capture-timeout", "-1"], ["view", "--camera", CAM, "--capture-timeout", "inf"],
        ["train", "--camera", CAM, "--epochs", "0"], ["train", "--camera", CAM, "--lr", "nan"],
        ["train", "--camera", CAM, "--width", "0"], ["train", "--camera", CAM, "--train-fraction", "1"],
        ["train", "--camera", CAM, "--frames", "-1"], ["train", "--camera", CAM, "--batch-size", "0"],
        ["train", "--camera", CAM, "--size", "8x8"], ["train", "--camera", CAM, "--size", "1_60x120"],
        ["evaluate", "--camera", CAM, "--threshold", "1.5"], ["evaluate", "--camera", CAM, "--threshold", "nan"],
        ["evaluate", "--paper-table", "--stops", "0"], ["evaluate", "--paper-table", "--epochs", "-1"],
        ["segment", "--camera", CAM, "--threshold", "-0.1"], ["segment", "--camera", CAM, "--frames", "-1"],
        ["segment", "--camera", CAM, "--step", "inf"],
        ["export", r, "--stop", "-1", "--out", t("x1")], ["export", r, "--stop", "nan", "--out", t("x2")],
        ["evaluate-shape", "--camera", CAM, "--stops", "0"], ["evaluate-shape", "--camera", CAM, "--step", "0"],
        ["evaluate-shape", "--camera", CAM, "--degree", "99"],
        ["evaluate-shape", "--camera", CAM, "--distance-bands", "nan"],
        ["evaluate-shape", "--camera", CAM, "--distance-bands", "0.6", "0.3"])
    add("option given twice", 2,
        ["render", "--camera", "emulated://paper?seed=1&seed=2", "--out", t("tw1")],
        ["render", "--camera", "emulated://paper?at=1", "--at", "2", "--out", t("tw2")],
        ["capture", "--camera", CAM, "--platform", "emulated://grbl?row=1&row=2", "--out", t("tw3.mcap")],
        ["segment", "--camera", f"{replay}&camera=dcam710", "--out", t("tw4")])
    add("camera name the recording does not hold", 2,
        ["export", r, "--stop", "0", "--camera", "zense", "--out", t("cam1")],
        ["train", "--recording", r, "--name", "zense", "--out", t("cam.pt")],
        ["evaluate", "--model", str(w.ckpt), "--recording", r, "--name", "zense"],
        ["segment", "--camera", f"replay://{r}?camera=zense", "--out", t("cam2")],
        ["export", r, "--stop", "7", "--out", t("cam3")])
    add("camera gave no frame at that stop", 1,
        ["export", r, "--stop", "1", "--camera", "dcam710", "--out", t("nf")])
    add("input that is not a recording", 2,
        ["info", str(w.fifo)], ["info", str(w.full)], ["info", str(w.ckpt)], ["info", t("missing.mcap")],
        ["info", r, str(w.other_run)], ["recover", str(w.fifo), t("rf.mcap")], ["export", str(w.ckpt), "--stop", "0",
                                                                               "--out", t("xf")],
        ["capture", "--camera", CAM, "--platform", GRBL, "--resume", str(w.fifo), "--out", t("rs.mcap")],
        ["segment", "--camera", f"replay://{w.fifo}", "--out", t("sf")])
    return out


def _hashes(folder: Path) -> dict[str, str]:
    return {str(p): hashlib.sha256(p.read_bytes()).hexdigest() for p in sorted(folder.rglob("*"))
            if p.is_file() and not p.is_symlink()}


def _strays(folder: Path) -> list[str]:
    return [p.name for p in folder.rglob("*") if ".tmp" in p.name or "berrysense-probe" in p.name
            or p.name.endswith(".partial")]


def test_every_subcommand_refuses_bad_input_in_one_line_and_loses_nothing(w, capsys):
    before = _hashes(w.dir)
    seen, failures = {}, []
    for cls, argv, code in cases(w):
        got = main(argv)
        err = capsys.readouterr().err
        lines = err.strip().splitlines()
        seen.setdefault(cls, 0)
        seen[cls] += 1
        ok = got == code and len(lines) == 1 and lines[0].startswith("berrysense") \
            and "Traceback" not in err and "internal error" not in err
        if not ok:
            failures.append(f"[{cls}] {' '.join(argv)} -> {got}: {err.strip()!r}")
    assert not failures, "\n".join(failures)
    after = _hashes(w.dir)
    changed = [p for p in before if before[p] != after.get(p)]
    assert not changed, f"input files changed: {changed}"
    assert not _strays(w.dir), _strays(w.dir)
    assert sum(seen.values()) >= 150, seen
    print("\n".join(f"{cls}: {n} instances" for cls, n in seen.items()))


def _main_on_a_full_disk(argv: list[str]) -> subprocess.CompletedProcess:
    """`berrysense ARGV` in a child under a file-size limit as a full disk would impose one: writes past
    2 kB fail with EFBIG. A child, because the limit binds every file its process writes, and the test
    runner's own log may be one."""
    def limit() -> None:
        signal.signal(signal.SIGXFSZ, signal.SIG_IGN)       # fail the write instead of killing the child
        resource.setrlimit(resource.RLIMIT_FSIZE, (2_000, resource.getrlimit(resource.RLIMIT_FSIZE)[1]))

    code = "import sys; from sensors.cli import main; sys.exit(main(sys.argv[1:]))"
    return subprocess.run([sys.executable, "-c", code, *argv], preexec_fn=limit, capture_output=True,
                          text=True, timeout=300, cwd=Path(__file__).resolve().parents[1])


@pytest.mark.parametrize("command", ["export", "recover", "capture"])
def test_a_full_disk_is_a_runtime_fault_in_one_line_that_leaves_nothing_half_written(w, tmp_path, command):
    before = _hashes(w.dir)
    out = tmp_path / "out"
    argv = {"export": ["export", str(w.rec), "--stop", "0", "--out", str(out)],
            "recover": ["recover", str(w.rec), str(out)],
            "capture": ["capture", "--camera", f"replay://{w.rec}?camera=d435", "--platform", GRBL,
                        "--out", str(out), "--no-progress", "--no-sheet", "--settle", "0"]}[command]
    run = _main_on_a_full_disk(argv)
    err = run.stderr.strip().splitlines()
    assert run.returncode == 1, run.stderr
    assert len(err) == 1 and ("File too large" in err[0] or "disk may be full" in err[0]), err
    assert not out.exists()                       # nothing under the output's name
    leftovers = [p.name for p in tmp_path.iterdir()]
    # A capture keeps what it had fsynced in OUT.partial (recover completes it); the others leave nothing.
    assert leftovers == (["out.partial"] if command == "capture" else []), leftovers
    assert _hashes(w.dir) == before


def test_the_python_api_refuses_bad_values_where_they_come_in(w, tmp_path):
    """The same classes through the library: a ValueError or RecordingError that names the problem."""
    from recordings import open_recording, recover
    from recordings.capture import CaptureSettings
    from segmentation import load_model, segment
    from segmentation.train import TrainConfig, pick_device
    from sensors import RecordingError, open_camera, open_platform

    writer = SessionWriter(tmp_path / "w.mcap")
    writer.add_camera("d435", STEREO)
    calls = {
        "retries=1.5": lambda: CaptureSettings(retries=1.5), "step='0.2'": lambda: CaptureSettings(step="0.2"),
        "start=nan": lambda: CaptureSettings(start=float("nan")), "warmup=True": lambda: CaptureSettings(warmup=True),
        "open_recording(123)": lambda: open_recording(123),
        "at=nan keyword": lambda: open_camera("emulated://paper", at=float("nan")),
        "seed=-1 keyword": lambda: open_camera("emulated://paper", seed=-1),
        "alarm_at=nan keyword": lambda: open_platform("emulated://grbl", alarm_at=float("nan")),
        "SessionWriter(folder)": lambda: SessionWriter(tmp_path),
        "write_stop(position=nan)": lambda: writer.write_stop(0, float("nan"), 1.0, {"d435": make_frame(0)}),
        "recover(x, x)": lambda: recover(w.rec, w.rec),
        "load_model(folder)": lambda: load_model(tmp_path), "segment(model, None)": lambda: segment(load_model(), None),
        "TrainConfig(epochs=0)": lambda: TrainConfig(epochs=0), "TrainConfig(size=(8, 8))": lambda: TrainConfig(size=(8, 8)),
        "TrainConfig(lr=nan)": lambda: TrainConfig(lr=float("nan")), "pick_device('tpu')": lambda: pick_device("tpu"),
    }
    for name, call in calls.items():
        with pytest.raises((ValueError, RecordingError)):
            call()
            pytest.fail(f"{name} was accepted")
    writer.close()
