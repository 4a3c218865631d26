"""Capture runs end to end: real GRBL driver on the emulated controller's pty, emulated and replayed
cameras, real recordings. Rows are 1 m (6 stops) and images tiny, so the tests stay quick."""
import os
import re
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import cv2
import numpy as np
import pytest

from recordings import SessionWriter, open_recording
from recordings.capture import CaptureSettings, run_capture
from sensors import RecordingError, open_camera, open_platform
from sensors.cli import main
from sensors.errors import OutputError
from tests.recordings.conftest import make_frame

ROOT = Path(__file__).resolve().parents[2]
ROW = CaptureSettings(row_length=1.0, step=0.2, settle=0.0, retries=2, capture_timeout=1.0)
GRBL = "emulated://grbl?row=1&time_scale=50&timeout=0.2&stall_timeout=0.3"


@pytest.fixture(scope="module")
def source(tmp_path_factory) -> Path:
    """A 3-frame recording of one 32x24 camera, replayed as a camera by the runs below."""
    path = tmp_path_factory.mktemp("source") / "src.mcap"
    with SessionWriter(path) as w:
        w.add_camera("cam", make_frame(0).device)
        for i in range(3):
            w.write_stop(i, 0.0, 1.7e9 + i, {"cam": make_frame(i + 1)})
    return path


def replay(source: Path, loop: bool = True) -> str:
    return f"replay://{source}?camera=cam&loop={int(loop)}"


def stop_indices(path) -> list[int]:
    with open_recording(path) as rec:
        return [s.index for s in rec.stops]


def test_a_row_is_recorded_stop_by_stop_where_the_platform_stands(tmp_path):
    cam = open_camera("emulated://paper?depth=32x24&row=1&seed=4&name=paper")
    with open_platform(GRBL + "&seed=4") as platform:
        result = run_capture([cam], platform, tmp_path / "run.mcap", ROW, progress=False)
        precision = platform.precision
    assert result.finished and result.indices == [0, 1, 2, 3, 4, 5]
    assert np.allclose(np.diff(result.positions), 0.2, atol=precision)
    with open_recording(tmp_path / "run.mcap") as rec:
        assert rec.complete and rec.cameras == ["paper"]
        assert [s.index for s in rec.stops] == result.indices and all(s.status == "complete" for s in rec.stops)
        assert [s.position for s in rec.stops] == pytest.approx([0.2 * i for i in range(6)], abs=precision)
        assert rec.metadata["step"] == 0.2 and rec.metadata["stop_count"] == 6
        # The emulated camera saw the row from the platform's position: same view as a camera put there.
        recorded = rec.stops[3].frames["paper"].truth.depth
    probe = open_camera("emulated://paper?depth=32x24&row=1&seed=4&at=0.6")
    with probe:
        assert np.array_equal(probe.capture().truth.depth, recorded)
    sheet = cv2.imread(str(result.sheet))
    assert result.sheet == tmp_path / "run.contact.png" and sheet.shape[0] > 6 * 100


@pytest.mark.parametrize("fault, error, recorded", [
    ("alarm_at=0.5", "PlatformAlarm: .*ALARM:1 Hard limit", [0, 1, 2]),
    ("stall_at=0.3", "PlatformTimeout: .*stopped making progress at 0.3000 m", [0, 1]),
    ("unplug_at=0.7", "PlatformDisconnected: .*serial port vanished", [0, 1, 2, 3]),
])
def test_a_platform_fault_halts_the_run_and_keeps_every_stop(tmp_path, source, fault, error, recorded):
    with open_camera(replay(source)) as cam, open_platform(f"{GRBL}&{fault}") as platform:
        result = run_capture([cam], platform, tmp_path / "run.mcap", ROW, progress=False)
    assert not result.finished and result.indices == recorded
    assert re.search(error, result.halted), result.halted
    with open_recording(tmp_path / "run.mcap") as rec:
        assert rec.complete                                   # closed cleanly despite the fault
        assert [s.index for s in rec.stops] == recorded
        assert any(e.level == "error" and "run halted after stop" in e.message for e in rec.events)


@pytest.mark.parametrize("noise", ["garbage=0.3&seed=2", "drop_replies=0.1&retries=8&seed=2"])
def test_a_noisy_link_still_finishes_the_row(tmp_path, source, noise):
    with open_camera(replay(source)) as cam, open_platform(f"{GRBL}&{noise}") as platform:
        result = run_capture([cam], platform, tmp_path / "run.mcap", ROW, progress=False)
        precision = platform.precision
    assert result.finished and stop_indices(tmp_path / "run.mcap") == list(range(6))
    assert np.allclose(np.diff(result.positions), 0.2, atol=precision)


def test_a_failing_camera_is_retried_then_the_stop_is_partial(tmp_path, source):
    # "short" has 3 frames and then ends for good; "cam" loops; "paper" times out once and recovers.
    cams = {"cam": open_camera(replay(source)), "short": open_camera(replay(source, loop=False)),
            "paper": open_camera("emulated://paper?depth=32x24&row=1&timeout_at=1")}
    with open_platform(GRBL) as platform:
        result = run_capture(cams, platform, tmp_path / "run.mcap", ROW, progress=False)
    assert result.finished
    assert result.statuses == ["complete"] * 3 + ["partial"] * 3
    assert len(result.faults) == 1 + 3 * 3                    # one timeout; 3 stops x 3 attempts
    with open_recording(tmp_path / "run.mcap") as rec:
        stop = rec.stops[4]
        assert stop.status == "partial" and "short: CameraDisconnected" in stop.reason
        assert "gave up after 3 attempts" in stop.reason
        assert stop.frames["short"] is None and stop.frames["cam"] is not None
        assert sum(e.level == "warn" for e in rec.events) == len(result.faults)


def test_every_camera_failing_makes_a_failed_stop(tmp_path, source):
    with open_camera(replay(source, loop=False)) as cam, open_platform(GRBL) as platform:
        result = run_capture([cam], platform, tmp_path / "run.mcap", ROW, progress=False)
    assert result.statuses == ["complete"] * 3 + ["failed"] * 3 and result.finished


def _cli(*args) -> list[str]:
    return [sys.executable, "-m", "sensors.cli", "capture", *args]


def _child(args, **kw) -> subprocess.Popen:
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    # A shell without job control starts background jobs with SIGINT ignored, and a child inherits
    # that; a terminal's Ctrl-C reaches a capture with SIGINT as it is by default.
    return subprocess.Popen(args, cwd=ROOT, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL), **kw)


def _wait_for_stops(path: Path, count: int, child: subprocess.Popen, timeout: float = 60.0) -> int:
    """Stops on disk in the recording `path` is being written to (its .partial until it is closed)."""
    path = path.with_name(path.name + ".partial")
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        assert child.poll() is None, child.communicate()
        if path.exists():
            try:
                seen = len(stop_indices(path))
            except Exception:   # noqa: BLE001 - the file is still being written
                seen = 0
            if seen >= count:
                return seen
        time.sleep(0.05)
    raise AssertionError(f"{path}: fewer than {count} stops after {timeout} s")


def test_sigkill_loses_no_completed_stop_and_resume_finishes_the_row(tmp_path, source):
    first, second = tmp_path / "run.mcap", tmp_path / "run.part2.mcap"
    camera = replay(source)
    slow = "emulated://grbl?row=1&time_scale=2"            # ~1.1 s per stop: time to kill mid-run
    child = _child(_cli("--camera", camera, "--platform", slow, "--row-length", "1", "--settle", "0",
                        "--out", str(first), "--no-progress"))
    try:
        seen = _wait_for_stops(first, 2, child)
    finally:
        child.send_signal(signal.SIGKILL)
        child.wait()
    # Killed outright, the capture never closed its recording: its stops are in run.mcap.partial.
    assert not first.exists()
    first = first.with_name(first.name + ".partial")
    kept = stop_indices(first)
    assert len(kept) >= seen and kept == list(range(len(kept))) and len(kept) < 6
    code = main(["capture", "--camera", camera, "--platform", GRBL, "--settle", "0", "--resume", str(first),
                 "--out", str(second), "--no-progress", "--no-sheet"])
    assert code == 0
    recovered = tmp_path / "run.recovered.mcap"                # the killed part, made complete
    with open_recording([recovered, second]) as rec:
        indices = [s.index for s in rec.stops]
        assert indices == list(range(6))                       # no stop missing, none twice
        assert np.allclose(np.diff([s.position for s in rec.stops]), 0.2, atol=1e-5)
        assert rec.metadata["part"] == 2 and rec.metadata["resumes"] == "run.recovered.mcap"
    with open_recording(second) as rec:
        assert rec.stops[0].index == len(kept)


@pytest.mark.parametrize("stop, status, said", [(signal.SIGINT, 130, "interrupted by the operator (Ctrl-C)"),
                                                (signal.SIGTERM, 143, "stopped by SIGTERM"),
                                                (signal.SIGHUP, 129, "stopped by SIGHUP")])
def test_ctrl_c_sigterm_and_sighup_halt_the_platform_and_close_the_recording(tmp_path, source, stop, status, said):
    out = tmp_path / "run.mcap"
    child = _child(_cli("--camera", replay(source), "--platform", "emulated://grbl?row=1&time_scale=2",
                        "--row-length", "1", "--settle", "0", "--out", str(out), "--no-progress"))
    _wait_for_stops(out, 2, child)
    child.send_signal(stop)
    stdout, stderr = child.communicate(timeout=30)
    assert child.returncode == status, stderr
    assert f"halted: {said}".encode() in stdout and b"the platform was halted" in stdout
    assert not out.with_name(out.name + ".partial").exists()
    with open_recording(out) as rec:
        assert rec.complete and len(rec.stops) >= 2
        assert any(e.level == "warn" and said in e.message for e in rec.events)


def test_resume_refuses_a_different_step_and_a_finished_run(tmp_path, source):
    out = tmp_path / "run.mcap"
    assert main(["capture", "--camera", replay(source), "--platform", GRBL, "--row-length", "1", "--settle", "0",
                 "--out", str(out), "--no-progress", "--no-sheet"]) == 0
    with open_camera(replay(source)) as cam, open_platform(GRBL) as platform:
        with pytest.raises(ValueError, match="step 0.2 m, not 0.25 m"):
            run_capture([cam], platform, tmp_path / "b.mcap",
                        CaptureSettings(row_length=1.0, step=0.25), resume=out)
    assert main(["capture", "--camera", replay(source), "--platform", GRBL, "--resume", str(out),
                 "--out", str(tmp_path / "c.mcap")]) == 2


@pytest.mark.parametrize("kind", ["toml", "yaml"])
def test_flags_come_from_a_run_config_file(tmp_path, source, capsys, kind):
    config = tmp_path / f"run.{kind}"
    out = tmp_path / "run.mcap"
    sep = " =" if kind == "toml" else ":"
    config.write_text(f'camera{sep} ["{replay(source)}"]\nplatform{sep} "{GRBL}"\nrow-length{sep} 0.6\n'
                      f'step{sep} 0.3\nsettle{sep} 0.0\nretries{sep} 1\nout{sep} "{out}"\nno_progress{sep} true\n')
    assert main(["capture", "--config", str(config)]) == 0
    assert "3 stop(s) recorded" in capsys.readouterr().out
    with open_recording(out) as rec:
        assert [s.position for s in rec.stops] == pytest.approx([0.0, 0.3, 0.6], abs=1e-5)
        assert f"row-length{sep} 0.6".encode() in rec.attachments[f"run_config.{kind}"]
        assert rec.metadata["retries"] == 1


def test_emulated_preset_and_bad_usage(capsys):
    from recordings.cli_capture import devices_for
    from types import SimpleNamespace
    args = SimpleNamespace(camera=None, platform=None, settle=None, emulated=True, row_length=None, resume=None,
                           seed=3, time_scale=20.0)
    cameras, platform, settle = devices_for(args)
    assert cameras == ["emulated://d435?seed=3&row=35.0", "emulated://dcam710?seed=3&row=35.0"]
    assert platform == "emulated://grbl?seed=3&row=35.0&time_scale=20.0" and settle == pytest.approx(0.025)
    assert main(["capture", "--row-length", "1"]) == 2
    assert "name at least one --camera URI" in capsys.readouterr().err


def test_the_run_loop_has_no_emulator_branch():
    source = (ROOT / "recordings" / "capture.py").read_text().lower()
    assert "emulat" not in source


def test_ctrl_c_mid_move_leaves_the_platform_halted(tmp_path, source):
    # SIGINT to this process, as a Ctrl-C in a terminal: Python raises KeyboardInterrupt in the run loop.
    # (Python raises it only where SIGINT was not ignored when it started: see _child.)
    previous = signal.signal(signal.SIGINT, signal.default_int_handler)
    with open_camera(replay(source)) as cam, open_platform("emulated://grbl?row=1&time_scale=2") as platform:
        timer = threading.Timer(1.6, os.kill, (os.getpid(), signal.SIGINT))
        timer.start()
        try:
            result = run_capture([cam], platform, tmp_path / "run.mcap", ROW, progress=False)
        finally:
            timer.cancel()
            signal.signal(signal.SIGINT, previous)
        report = platform.status()
        held = platform.position()
        time.sleep(0.2)
        assert report.state == "Idle" and platform.position() == held      # halted, not drifting on
    assert result.interrupted and not result.finished and 1 <= len(result.indices) < 6
    with open_recording(tmp_path / "run.mcap") as rec:
        assert rec.complete and [s.index for s in rec.stops] == result.indices


def test_an_existing_recording_is_kept_unless_overwrite_is_asked(tmp_path, source, capsys):
    out = tmp_path / "run.mcap"
    args = ["capture", "--camera", replay(source), "--platform", GRBL, "--row-length", "0.2", "--settle", "0",
            "--out", str(out), "--no-progress", "--no-sheet"]
    assert main(args) == 0
    before = out.read_bytes()
    assert main(args) == 2
    assert "already exists" in capsys.readouterr().err and out.read_bytes() == before
    assert main(args + ["--overwrite"]) == 0
    assert stop_indices(out) == [0, 1]


def test_a_leftover_partial_is_refused_before_any_device_is_opened(tmp_path, source, capsys):
    # The stops of a capture that was killed: kept whatever --overwrite says, and refused before the
    # platform is opened (opening it homes it), so a port that is not there is never reached.
    leftover = tmp_path / "run.mcap.partial"
    leftover.write_bytes(b"stops of a killed capture")
    args = ["capture", "--camera", replay(source), "--platform", "grbl:///dev/nonexistent-tty", "--out",
            str(tmp_path / "run.mcap"), "--no-progress", "--overwrite"]
    assert main(args) == 2
    err = capsys.readouterr().err
    assert "run.mcap.partial exists" in err and "berrysense recover" in err and "GRBL port" not in err
    assert leftover.read_bytes() == b"stops of a killed capture"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["run.mcap.partial"]


def test_a_contact_sheet_that_cannot_be_written_keeps_the_runs_summary_and_status(tmp_path, source, capsys,
                                                                                 monkeypatch):
    import recordings.capture

    def full_disk(*args, **kwargs):
        raise OutputError("cannot write run.contact.png: No space left on device; nothing was written under "
                          "that name")
    monkeypatch.setattr(recordings.capture, "write_contact_sheet", full_disk)
    out = tmp_path / "run.mcap"
    assert main(["capture", "--camera", replay(source), "--platform", GRBL, "--row-length", "0.2", "--settle",
                 "0", "--out", str(out), "--no-progress"]) == 0
    said = capsys.readouterr().out
    assert "2 stop(s) recorded" in said and "contact sheet not written: cannot write run.contact.png" in said
    assert stop_indices(out) == [0, 1]


def test_resuming_a_killed_runs_partial_names_the_new_part_after_the_run(tmp_path, source):
    run = tmp_path / "run.mcap"
    assert main(["capture", "--camera", replay(source), "--platform", GRBL, "--row-length", "1", "--settle", "0",
                 "--out", str(run), "--no-progress", "--no-sheet"]) == 0
    killed = tmp_path / "run.mcap.partial"                 # what a capture killed outright leaves
    data = run.read_bytes()
    killed.write_bytes(data[: len(data) * 2 // 3])
    run.unlink()
    assert main(["capture", "--camera", replay(source), "--platform", GRBL, "--settle", "0", "--resume",
                 str(killed), "--no-progress", "--no-sheet"]) == 0
    assert sorted(p.name for p in tmp_path.iterdir()) == ["run.mcap.partial", "run.part2.mcap", "run.recovered.mcap"]
    assert stop_indices(tmp_path / "run.recovered.mcap") + stop_indices(tmp_path / "run.part2.mcap") == list(range(6))


def test_a_run_starting_along_the_row_stops_at_its_end(tmp_path, source):
    out = tmp_path / "run.mcap"
    assert main(["capture", "--camera", replay(source), "--platform", GRBL, "--row-length", "1", "--start", "0.4",
                 "--settle", "0", "--out", str(out), "--no-progress", "--no-sheet"]) == 0
    with open_recording(out) as rec:
        assert [s.position for s in rec.stops] == pytest.approx([0.4, 0.6, 0.8, 1.0], abs=1e-5)
    assert main(["capture", "--camera", replay(source), "--platform", GRBL, "--row-length", "1", "--start", "0.9",
                 "--settle", "0", "--out", str(tmp_path / "b.mcap"), "--no-progress", "--no-sheet"]) == 2


def test_a_row_with_failed_stops_exits_with_a_fault(tmp_path, source, capsys):
    out = tmp_path / "run.mcap"
    code = main(["capture", "--camera", replay(source, loop=False), "--platform", GRBL, "--row-length", "1",
                 "--settle", "0", "--retries", "0", "--out", str(out), "--no-progress", "--no-sheet"])
    assert code == 1 and "3 failed" in capsys.readouterr().out
    assert stop_indices(out) == list(range(6))


def test_a_camera_that_cannot_start_is_logged_in_the_recording(tmp_path, source):
    from sensors import CameraError

    class Unpowered(type(open_camera(replay(source)))):
        def _start(self):
            raise CameraError("no power on the USB hub")

    out = tmp_path / "run.mcap"
    camera = Unpowered(open_recording(source), "cam")
    with open_platform(GRBL) as platform, pytest.raises(CameraError, match="no power"):
        run_capture([camera], platform, out, ROW, progress=False)
    with open_recording(out) as rec:
        assert any("could not start" in e.message and "no power" in e.message for e in rec.events)


def test_internal_uris_carry_the_users_numbers_exactly():
    from types import SimpleNamespace
    from recordings.cli_capture import devices_for
    args = SimpleNamespace(camera=["emulated://paper?depth=32x24"], platform=None, settle=None, emulated=True,
                           row_length=1000000.0, resume=None, seed=2, time_scale=1 / 3)
    cameras, platform, _ = devices_for(args)
    assert cameras == ["emulated://paper?depth=32x24&seed=2&row=1000000.0"]
    assert platform == "emulated://grbl?seed=2&row=1000000.0&time_scale=0.3333333333333333"


def test_resume_keeps_an_earlier_recovered_copy_and_an_unclosed_recording(tmp_path, source, capsys):
    killed = tmp_path / "run.mcap.partial"
    data = source.read_bytes()
    killed.write_bytes(data[: len(data) * 2 // 3])             # a capture killed outright
    (tmp_path / "run.recovered.mcap").write_bytes(b"an earlier recovery the user kept")
    args = ["capture", "--camera", replay(source), "--platform", GRBL, "--resume", str(killed), "--out",
            str(tmp_path / "part2.mcap"), "--no-progress", "--no-sheet"]
    assert main(args) == 2
    assert "run.recovered.mcap already exists" in capsys.readouterr().err
    assert (tmp_path / "run.recovered.mcap").read_bytes() == b"an earlier recovery the user kept"
    # A new recording never replaces the .partial an earlier killed capture left.
    (tmp_path / "new.mcap.partial").write_bytes(b"stops of a killed capture")
    with pytest.raises(RecordingError, match="new.mcap.partial exists"):
        SessionWriter(tmp_path / "new.mcap", overwrite=True)
    assert (tmp_path / "new.mcap.partial").read_bytes() == b"stops of a killed capture"
