"""SessionWriter: record a capture session as a ROS 2 MCAP file that survives a crash.

Every stop's messages are written, then its /capture/stop message, then the chunk in progress is closed,
flushed and fsynced, so a writer killed at any moment loses at most the stop it was writing. Until it is
closed the recording is written beside its name as NAME.partial (an earlier file of that name stays as it
was until then); closing renames it onto NAME, so a file under the output's name is always a closed
recording. A writer killed outright leaves NAME.partial, which `berrysense recover` completes. Session facts
go into MCAP metadata records, calibration and run config into attachments (see recordings.topics for
the topics and recordings.schemas for the message definitions).

A live view (recordings.live) is handed every message as it is encoded for the file: the same topics,
schemas and CDR bytes, encoded once. With no path, nothing is recorded and the messages go only to it.
"""
from __future__ import annotations

import json
import math
import os
import struct
import time
from importlib import metadata as _pkg_metadata
from pathlib import Path
from typing import Iterable, Mapping, Optional, Protocol, Sequence

import mcap
import mcap_ros2
import numpy as np
from mcap_ros2._dynamic import serialize_dynamic
from scipy.spatial.transform import Rotation

from recordings import schemas, topics as T
from recordings.mcap_file import McapFileWriter
from recordings.mcap_format import COMPRESSIONS
from sensors.camera import check_name
from sensors.errors import OutputError, RecordingError
from sensors.frame import DeviceInfo, RGBDFrame
from sensors.outputs import check_output, partial_path
from sensors.geometry import Extrinsics, Intrinsics

FORMAT = "berrysense-recording"
FORMAT_VERSION = "1"
STATUSES = ("complete", "partial", "failed")
# Measured with tests/benchmarks/bench_recordings.py on camera-like images: zstd level 1 makes files
# 1.29x smaller, where lz4 and zstd level -1 manage 1.05x (noisy 8-bit colour barely compresses) and
# level 3 costs 3x the CPU for 1.36x. zstd -1 is the fastest that compresses at all (lz4 is never
# better: same ratio, slower), so streaming at 30 fps on a slow core should pass level=-1.
DEFAULT_COMPRESSION = "zstd"
DEFAULT_LEVEL = 1
DEFAULT_CHUNK_SIZE = 8 * 1024 * 1024
# rosbag2's offered_qos_profiles (YAML): reliable, transient local (latched), keep-all history.
LATCHED_QOS = """- history: 3
  depth: 0
  reliability: 1
  durability: 1
  deadline:
    sec: 0
    nsec: 0
  lifespan:
    sec: 0
    nsec: 0
  liveliness: 1
  liveliness_lease_duration:
    sec: 0
    nsec: 0
  avoid_ros_namespace_conventions: false"""


class LiveSink(Protocol):
    """Takes every message a SessionWriter writes (recordings.live.LiveServer); must return at once."""

    def offer(self, topic: str, schema: str, payload: Sequence, log_time: int) -> None:
        """schema: the ros2msg name; payload: bytes-like pieces of the CDR message; log_time: ns."""


def software_version() -> str:
    try:
        return _pkg_metadata.version("berrysense")
    except _pkg_metadata.PackageNotFoundError:
        return "source tree (not installed)"


class SessionWriter:
    """Write one capture session (or one part of a resumed run) to an MCAP file.

    path: the .mcap file to create (an existing file is an error unless overwrite=True; it is replaced
    when the recording is closed), or None to record nothing (a live view only). `partial` is where it
    is written until then (path + ".partial"; one left by an earlier writer that was killed is an error:
    it holds that writer's stops).
    session: session facts (row, step, operator, emulator parameters...) as str -> str/number/bool;
    stored in the `session` metadata record. attachments: name -> bytes (e.g. the run config file).
    compression: "zstd" (default), "lz4" or "none"; level: the compressor's level (default: zstd 1, lz4 0);
    chunk_size: bytes of uncompressed chunk.
    live: also hand every message to this sink (a live view).
    Use as a context manager, or call close(); leaving the context through an exception logs it on
    /rosout first.
    """

    def __init__(self, path: str | os.PathLike | None, session: Optional[Mapping] = None,
                 attachments: Optional[Mapping[str, bytes]] = None, *, compression: str = DEFAULT_COMPRESSION,
                 level: Optional[int] = None, chunk_size: int = DEFAULT_CHUNK_SIZE,
                 overwrite: bool = False, live: Optional[LiveSink] = None) -> None:
        if compression not in COMPRESSIONS:
            raise ValueError(f"unknown compression {compression!r}; use one of {', '.join(COMPRESSIONS)}")
        self.path = None if path is None else Path(path)
        self.partial = None if path is None else partial_path(self.path)
        self.live = live
        if self.path is not None:
            try:
                check_recording_output(self.path, overwrite=overwrite)
            except ValueError as e:
                raise RecordingError(f"{e} (a resumed run writes a new part)") from None
        self.session = dict(session or {})
        for key, value in self.session.items():
            if not isinstance(key, str) or not isinstance(value, (str, int, float, bool)) and value is not None:
                raise ValueError(f"session fact {key!r}={value!r}: keys must be str and values str, "
                                 "number or bool")
        for name, data in (attachments or {}).items():
            if not isinstance(data, (bytes, bytearray)):
                raise ValueError(f"attachment {name!r} must be bytes, got {type(data).__name__}")
        try:
            self._file = None
            if self.partial is not None:
                self.partial.parent.mkdir(parents=True, exist_ok=True)
                self._file = open(self.partial, "xb")
        except OSError as e:
            raise OutputError(f"cannot create recording {self.partial}: {e.strerror}") from None
        if level is None and compression == "zstd":
            level = DEFAULT_LEVEL
        # CDR encoders from mcap-ros2-support, one per schema.
        self._encoders = {name: serialize_dynamic(name, text)[name] for name, text in schemas.SCHEMAS.items()}
        self._schemas: dict[str, int] = {}
        self._channels: dict[str, int] = {}
        self._cameras: dict[str, tuple[DeviceInfo, Optional[Extrinsics]]] = {}
        self._calibrated: set[str] = set()
        self._last_index: Optional[int] = None
        self._sequence = 0
        self._closed = False
        self.stops_written = 0
        try:
            self._start(compression, level, chunk_size, attachments or {})
        except OSError as e:
            self._broken(f"cannot write the session header: {e.strerror or e}")

    def _start(self, compression: str, level: Optional[int], chunk_size: int,
               attachments: Mapping[str, bytes]) -> None:
        self._mcap = _NoFile() if self._file is None else McapFileWriter(
            self._file, profile="ros2", library=_library(), compression=compression, level=level,
            chunk_size=chunk_size)
        self._schemas = {name: self._mcap.add_schema(name, "ros2msg", text.encode())
                         for name, text in schemas.SCHEMAS.items()}
        self._mcap.add_metadata("berrysense", {
            "format": FORMAT, "format_version": FORMAT_VERSION, "software_version": software_version(),
            "created": _iso(time.time()), "compression": compression,
            "compression_level": "" if level is None else str(level)})
        self._mcap.add_metadata("session", {k: _text(v) for k, v in self.session.items()})
        self._mcap.add_metadata("session_json", {"json": json.dumps(self.session)})
        for name, data in attachments.items():
            self._attach(name, bytes(data))
        self._sync()

    # -- session structure ---------------------------------------------------------------------------

    def add_camera(self, name: str, info: DeviceInfo, mount: Optional[Extrinsics] = None) -> None:
        """Declare a camera recorded under `name` (its topic namespace), before the first stop.

        mount: the camera's depth optical frame in base_link (maps optical-frame points to base_link, m).
        """
        self._check_open()
        check_name(name)
        if name in self._cameras:
            raise ValueError(f"camera {name!r} was already added to this recording")
        if self._last_index is not None:
            raise ValueError(f"camera {name!r} added after the first stop; add every camera before write_stop")
        if not isinstance(info, DeviceInfo):
            raise ValueError(f"camera {name!r}: info must be a DeviceInfo, got {type(info).__name__}")
        if mount is not None and not isinstance(mount, Extrinsics):
            raise ValueError(f"camera {name!r}: mount must be Extrinsics or None")
        self._cameras[name] = (info, mount)
        self._mcap.add_metadata(f"camera/{name}", {
            "model": info.model, "serial": info.serial, "firmware": info.firmware,
            "emulated": "true" if info.emulated else "false",
            "mount": mount_json(mount)})
        if mount is not None:
            self._write(T.TF_STATIC, "tf2_msgs/msg/TFMessage", {"transforms": [
                _transform(time.time(), "base_link", T.optical_frame(name, "depth"), mount)]}, time.time())
        self._sync()

    @property
    def cameras(self) -> list[str]:
        return list(self._cameras)

    # -- data ----------------------------------------------------------------------------------------

    def write_stop(self, index: int, position: float, time: float,
                   frames: Mapping[str, Optional[RGBDFrame]], status: str = "complete",
                   reason: str = "") -> None:
        """Write one capture stop and make it durable (flush + fsync) before returning.

        index: stop number (strictly increasing; a resumed part continues the numbering).
        position: platform position along the row (m). time: host clock of the stop (s).
        frames: camera name -> its frame, or None where the camera gave none.
        status: "complete", "partial" or "failed"; reason says why it is not complete.
        """
        self._check_open()
        index = int(index)
        if index < 0 or (self._last_index is not None and index <= self._last_index):
            raise ValueError(f"stop index {index} must be >= 0 and greater than the last one written "
                             f"({self._last_index})")
        if status not in STATUSES:
            raise ValueError(f"stop status {status!r} must be one of {', '.join(STATUSES)}")
        unknown = sorted(set(frames) - set(self._cameras))
        if unknown:
            raise ValueError(f"stop {index}: frames for camera(s) {', '.join(unknown)} that were never "
                             f"added; call add_camera first (cameras: {', '.join(self._cameras) or 'none'})")
        for name, frame in frames.items():
            if frame is not None:
                _check_frame(name, frame)
        position, stop_time = float(position), float(time)
        if not (math.isfinite(position) and math.isfinite(stop_time)):
            raise ValueError(f"stop {index}: position {position!r} m and time {stop_time!r} s must be finite")
        captured = [n for n in self._cameras if frames.get(n) is not None]
        try:
            self._write_stop(index, position, stop_time, frames, captured, status, reason)
        except OSError as e:
            self._broken(f"cannot write stop {index}: {e.strerror or e}")
        self._last_index = index
        self.stops_written += 1

    def _write_stop(self, index: int, position: float, stop_time: float, frames, captured: list[str],
                    status: str, reason: str) -> None:
        for name in captured:
            self._write_frame(index, name, frames[name])
        pose = np.eye(4)
        pose[0, 3] = position
        self._write(T.TF, "tf2_msgs/msg/TFMessage", {"transforms": [
            _transform(stop_time, "odom", "base_link", Extrinsics.from_matrix(pose))]}, stop_time, index)
        self._write(T.ODOM, "nav_msgs/msg/Odometry", {
            "header": {"stamp": T.stamp(stop_time), "frame_id": "odom"}, "child_frame_id": "base_link",
            "pose": {"pose": {"position": {"x": position, "y": 0.0, "z": 0.0},
                              "orientation": {"x": 0.0, "y": 0.0, "z": 0.0, "w": 1.0}},
                     "covariance": [0.0] * 36},
            "twist": {"twist": {"linear": {"x": 0.0, "y": 0.0, "z": 0.0},
                                "angular": {"x": 0.0, "y": 0.0, "z": 0.0}}, "covariance": [0.0] * 36}},
            stop_time, index)
        # Written last: a stop counts as recorded only once this message is on disk.
        self._write(T.CAPTURE_STOP, "berrysense_msgs/msg/CaptureStop", {
            "header": {"stamp": T.stamp(stop_time), "frame_id": "base_link"}, "index": index,
            "position": position, "time": stop_time, "status": status, "reason": str(reason),
            "cameras": captured, "missing": [n for n in self._cameras if n not in captured]},
            stop_time, index)
        self._sync()

    def log(self, level: str, message: str, time: Optional[float] = None, name: str = "berrysense") -> None:
        """Record an event or fault on /rosout. level: debug, info, warn, error or fatal; time: host s."""
        self._check_open()
        if level not in schemas.LOG_LEVELS:
            raise ValueError(f"log level {level!r} must be one of {', '.join(schemas.LOG_LEVELS)}")
        t = _now() if time is None else float(time)
        try:
            self._write(T.ROSOUT, "rcl_interfaces/msg/Log", {
                "stamp": T.stamp(t), "level": schemas.LOG_LEVELS[level], "name": name, "msg": str(message),
                "file": "", "function": "", "line": 0}, t)
            self._sync()
        except OSError as e:
            self._broken(f"cannot write an event: {e.strerror or e}")

    def close(self) -> None:
        """Write the summary and footer, fsync and close. Closing twice is a no-op."""
        if self._closed:
            return
        self._closed = True
        if self._file is None:
            return
        try:
            self._mcap.finish()
            self._file.flush()
            os.fsync(self._file.fileno())
            self._file.close()
        except OSError as e:
            self._broken(f"cannot close the recording: {e.strerror or e}")
        try:
            os.replace(self.partial, self.path)
        except OSError as e:
            self._broken(f"cannot rename it onto {self.path}: {e.strerror or e}",
                         fix=f"Make {self.path} writable (or choose another name)")
        _fsync_folder(self.path.parent)

    def __enter__(self) -> "SessionWriter":
        return self

    def __exit__(self, exc_type, exc, tb) -> None:
        if exc_type is not None and not self._closed:
            try:
                self.log("error", f"session ended by {exc_type.__name__}: {exc}")
            except Exception:  # noqa: BLE001 - closing the file matters more than the log line
                pass
        self.close()

    # -- internals -----------------------------------------------------------------------------------

    def _check_open(self) -> None:
        if self._closed:
            raise RecordingError(f"{self.path}: the recording is closed; open a new SessionWriter")

    def _write(self, topic: str, schema: str, message: dict, log_time: float, sequence: int = -1) -> None:
        if sequence < 0:
            self._sequence += 1
        channel = self._channels.get(topic)
        if channel is None:
            # rosbag2 replays a topic with the QoS recorded here: /tf_static must stay latched.
            metadata = {"offered_qos_profiles": LATCHED_QOS} if topic == T.TF_STATIC else {}
            channel = self._channels[topic] = self._mcap.add_channel(topic, "cdr", self._schemas[schema],
                                                                     metadata)
        encode = self._encoders[schema]
        image = schema == "sensor_msgs/msg/Image"
        payload = image_payload(encode, message) if image else [encode(message)]
        ns = T.nanoseconds(log_time)
        # Images get chunks of their own: a reader indexes them without inflating them.
        self._mcap.add_message(channel, ns, ns, sequence if sequence >= 0 else self._sequence, payload,
                               own_chunk=image)
        if self.live is not None:
            self.live.offer(topic, schema, payload, ns)

    def _sync(self) -> None:
        if self._file is not None:
            self._mcap.flush()
            os.fsync(self._file.fileno())

    def _broken(self, what: str, fix: str = "Free space or fix the disk") -> None:
        """The disk refused a write: nothing more can be appended safely; say what is kept."""
        self._closed = True
        try:
            self._file.close()
        except OSError:
            pass
        kept = "no stop" if self._last_index is None else f"every stop up to {self._last_index}"
        raise OutputError(f"{self.partial}: {what}; {kept} is safe in it. {fix}, then "
                             f"complete it with `berrysense recover {self.partial} {self.path}` (or resume "
                             "the run from it into a new part)") from None

    def _attach(self, name: str, data: bytes, media_type: str = "application/octet-stream") -> None:
        now = T.nanoseconds(_now())
        self._mcap.add_attachment(name, media_type, data, log_time=now, create_time=now)

    def _write_frame(self, index: int, cam: str, f: RGBDFrame) -> None:
        t = f.system_time
        streams: list[tuple[str, np.ndarray, str]] = [(T.DEPTH, f.depth, "16UC1")]
        if f.color is not None:
            streams.append((T.COLOR, f.color, "rgb8"))
        for stream, image in ((T.INFRA1, f.ir), (T.INFRA2, f.ir_right)):
            if image is not None:
                streams.append((stream, image, "mono8" if image.dtype == np.uint8 else "mono16"))
        if f.truth is not None:
            for field_name, stream in T.TRUTH.items():
                streams.append((stream, getattr(f.truth, field_name), ""))
        extras = sorted(f.extras)
        for name in extras:
            streams.append((T.extra_stream(name), np.asarray(f.extras[name]), ""))
        self._write(T.topic(cam, T.FRAME_INFO), "berrysense_msgs/msg/FrameInfo", {
            "header": {"stamp": T.stamp(t), "frame_id": T.optical_frame(cam, "depth")},
            "stop_index": index, "timestamp": f.timestamp, "system_time": f.system_time,
            "frame_number": f.frame_number, "depth_scale": f.depth_scale, "model": f.device.model,
            "serial": f.device.serial, "firmware": f.device.firmware, "emulated": f.device.emulated,
            "streams": [s for s, _, _ in streams], "extras": extras,
            "extras_dtypes": [str(np.asarray(f.extras[n]).dtype) for n in extras]}, t, index)
        self._write(T.topic(cam, T.DEPTH_INFO), "sensor_msgs/msg/CameraInfo",
                    _camera_info(f.depth_intrinsics, t, T.optical_frame(cam, "depth")), t, index)
        if f.color is not None:
            self._write(T.topic(cam, T.COLOR_INFO), "sensor_msgs/msg/CameraInfo",
                        _camera_info(f.color_intrinsics, t, T.optical_frame(cam, "color")), t, index)
            self._write(T.topic(cam, T.DEPTH_TO_COLOR), "realsense2_camera_msgs/msg/Extrinsics", {
                "rotation": f.depth_to_color.rotation.flatten(order="F").tolist(),
                "translation": f.depth_to_color.translation.tolist()}, t, index)
        for stream, image, encoding in streams:
            self._write(T.topic(cam, stream), "sensor_msgs/msg/Image",
                        T.image_message(image, t, T.optical_frame(cam, stream), encoding), t, index)
        if cam not in self._calibrated:
            self._calibrated.add(cam)
            self._write_calibration(cam, f)

    def _write_calibration(self, cam: str, f: RGBDFrame) -> None:
        """The camera's calibration as an attachment and the colour frame on /tf_static, at its first frame."""
        mount = self._cameras[cam][1]
        calib = {"camera": cam, "model": f.device.model, "serial": f.device.serial,
                 "depth_scale": f.depth_scale, "depth_intrinsics": _intrinsics_json(f.depth_intrinsics),
                 "color_intrinsics": _intrinsics_json(f.color_intrinsics),
                 "depth_to_color": None if f.depth_to_color is None else f.depth_to_color.matrix.tolist(),
                 "mount": None if mount is None else mount.matrix.tolist()}
        self._attach(f"calibration/{cam}.json", json.dumps(calib, indent=1).encode(), "application/json")
        if f.depth_to_color is not None:
            self._write(T.TF_STATIC, "tf2_msgs/msg/TFMessage", {"transforms": [
                _transform(f.system_time, T.optical_frame(cam, "depth"), T.optical_frame(cam, "color"),
                           f.depth_to_color.inverse())]}, f.system_time)


class _NoFile:
    """Stands in for the MCAP file of a session that is not recorded (path=None: a live view only)."""

    def add_schema(self, name: str, encoding: str, data: bytes) -> int:
        return 0

    def add_channel(self, topic: str, message_encoding: str, schema_id: int, metadata=None) -> int:
        return 0

    def add_metadata(self, name: str, data: dict) -> None:
        pass

    def add_attachment(self, *args, **kwargs) -> None:
        pass

    def add_message(self, *args, **kwargs) -> None:
        pass


def image_payload(encode, message: dict) -> list:
    """CDR of a sensor_msgs/Image without copying its pixels: `data` is the last field, a uint32 length
    then the bytes, so the encoding of the message with empty data, its length patched, followed by
    the pixel buffer is byte for byte the encoding of the whole message."""
    pixels = message["data"]
    head = encode(dict(message, data=b""))
    if head[-4:] != b"\0\0\0\0":
        raise AssertionError("unexpected CDR layout of sensor_msgs/Image")
    return [head[:-4] + struct.pack("<I", len(pixels)), pixels]


def mount_json(mount: Optional[Extrinsics]) -> str:
    """A camera's mount as its metadata record holds it: the 4x4 matrix (camera to base_link, m) as
    JSON, or null where it is not known."""
    return json.dumps(None if mount is None else mount.matrix.tolist())


def check_recording_output(path: str | os.PathLike, inputs: Iterable[str | os.PathLike] = (),
                           overwrite: bool = False) -> Path:
    """check_output for a recording, which also refuses one whose NAME.partial exists, whatever
    `overwrite` says: it holds the stops of an earlier writer that was stopped before it could close
    it. ValueError (check_output's refusals) or RecordingError (the .partial); returns the path."""
    path = check_output(path, inputs, overwrite, "recording")
    partial = partial_path(path)
    if os.path.lexists(partial):
        raise RecordingError(f"{partial} exists: it holds the stops of an earlier recording whose writer was "
                             f"stopped before it could close it; complete it with `berrysense recover "
                             f"{partial} FILE`, or move it away")
    return path


def _fsync_folder(folder: Path) -> None:
    """Make a rename durable (the folder's entry), where the file system allows it."""
    try:
        fd = os.open(folder if str(folder) else ".", os.O_RDONLY)
    except OSError:
        return
    try:
        os.fsync(fd)
    except OSError:
        pass
    finally:
        os.close(fd)


def _library() -> str:
    mcap_version = getattr(mcap, "__version__", "")
    return f"berrysense {software_version()} (mcap {mcap_version}, mcap-ros2-support {mcap_ros2.__version__})"


def _check_frame(cam: str, f: RGBDFrame) -> None:
    """Refuse a frame that could not be rebuilt from the recording, before any of the stop is written."""
    where = f"camera {cam!r}"
    if not isinstance(f, RGBDFrame):
        raise ValueError(f"{where}: expected an RGBDFrame or None, got {type(f).__name__}")
    if f.depth.dtype != np.uint16 or f.depth.ndim != 2:
        raise ValueError(f"{where}: depth must be (H, W) uint16, got {f.depth.shape} {f.depth.dtype}")
    if f.color is not None and (f.color.dtype != np.uint8 or f.color.ndim != 3 or f.color.shape[2] != 3
                                or f.color_intrinsics is None or f.depth_to_color is None):
        raise ValueError(f"{where}: colour must be (h, w, 3) uint8 with color_intrinsics and depth_to_color")
    for name in ("ir", "ir_right"):
        image = getattr(f, name)
        if image is not None and (image.ndim != 2 or image.dtype not in (np.uint8, np.uint16)):
            raise ValueError(f"{where}: {name} must be (H, W) uint8 or uint16, got {image.shape} {image.dtype}")
    streams = set()
    for name, value in f.extras.items():
        if not isinstance(name, str) or not name:
            raise ValueError(f"{where}: extras name {name!r} must be a non-empty string")
        if T.extra_stream(name) in streams:
            raise ValueError(f"{where}: extras {name!r} clashes with another extra once made a topic name")
        streams.add(T.extra_stream(name))
        shape = np.shape(value)
        if shape[:2] != f.depth.shape:
            raise ValueError(f"{where}: extras {name!r} has shape {shape}; extras are (H, W) maps on the "
                             f"depth grid {f.depth.shape}")
        T.image_encoding(np.asarray(value))


def _camera_info(k: Intrinsics, t: float, frame_id: str) -> dict:
    return {"header": {"stamp": T.stamp(t), "frame_id": frame_id}, "height": k.height, "width": k.width,
            "distortion_model": k.model, "d": list(k.coeffs),
            "k": [k.fx, 0.0, k.cx, 0.0, k.fy, k.cy, 0.0, 0.0, 1.0],
            "r": [1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0],
            "p": [k.fx, 0.0, k.cx, 0.0, 0.0, k.fy, k.cy, 0.0, 0.0, 0.0, 1.0, 0.0],
            "binning_x": 0, "binning_y": 0,
            "roi": {"x_offset": 0, "y_offset": 0, "height": 0, "width": 0, "do_rectify": False}}


def _intrinsics_json(k: Optional[Intrinsics]) -> Optional[dict]:
    if k is None:
        return None
    return {"width": k.width, "height": k.height, "fx": k.fx, "fy": k.fy, "cx": k.cx, "cy": k.cy,
            "model": k.model, "coeffs": list(k.coeffs)}


def _transform(t: float, parent: str, child: str, e: Extrinsics) -> dict:
    """geometry_msgs/TransformStamped placing `child` in `parent` (e maps child points to parent)."""
    x, y, z, w = _quaternion(e.rotation)
    tx, ty, tz = (float(v) for v in e.translation)
    return {"header": {"stamp": T.stamp(t), "frame_id": parent}, "child_frame_id": child,
            "transform": {"translation": {"x": tx, "y": ty, "z": tz},
                          "rotation": {"x": x, "y": y, "z": z, "w": w}}}


def _quaternion(r: np.ndarray) -> tuple[float, float, float, float]:
    x, y, z, w = Rotation.from_matrix(r).as_quat()
    return float(x), float(y), float(z), float(w)


def _text(value) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    return "" if value is None else str(value)


def _iso(t: float) -> str:
    return time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime(t))


def _now() -> float:
    return time.time()
