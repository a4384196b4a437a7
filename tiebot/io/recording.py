"""The recording contract: RGB-D frames and their annotations in one MCAP file.

See ``docs/recording.md`` for the full contract. In short, a recording holds, per frame
(messages of one frame share one log time, in nanoseconds):

==========================  ==============================  =====================================
topic                       schema                          content
==========================  ==============================  =====================================
``/camera/color``           foxglove.RawImage               ``rgb8`` (CompressedImage also read)
``/camera/depth``           foxglove.RawImage               ``32FC1`` metres (``16UC1`` mm read)
``/camera/calibration``     foxglove.CameraCalibration      K, D (plumb_bob), width, height
``/tf``                     foxglove.FrameTransform         pose of the camera frame in ``world``
``/tie/mask``               foxglove.RawImage               optional, ``mono8``, 255 = cloth
``/tie/points``             foxglove.PointCloud             optional, x y z (world) + rgb
``/tie/matches``            foxglove.PointCloud             optional, frame t-1 → t pairs
``/tie/keypoints``          foxglove.PosesInFrame           optional, oriented keypoints (world)
``/tie/mesh``               foxglove.SceneUpdate            optional, estimated mesh (world)
``/tie/mesh_gt``            foxglove.SceneUpdate            optional, ground-truth mesh (world)
``/tie/mask_gt``            foxglove.RawImage               optional, ``mono8`` true visible cloth
``/tie/uv_gt``              foxglove.RawImage               optional, ``32FC2`` true material UV
==========================  ==============================  =====================================

File-level facts (case name, phase boundaries, generator parameters) are MCAP metadata
records. A ROS 2 bag in MCAP (``sensor_msgs/msg/Image`` and ``CameraInfo``, cdr) is read
too; its topics are found by name or given explicitly with :class:`Topics`.
"""

from __future__ import annotations

import json
from collections.abc import Iterable
from dataclasses import dataclass, field, fields, replace
from pathlib import Path

import numpy as np
from mcap.exceptions import McapError
from mcap.reader import make_reader
from mcap.writer import CompressionType
from mcap.writer import Writer as McapWriter
from mcap_protobuf.decoder import DecoderFactory as ProtobufDecoders
from mcap_protobuf.schema import register_schema
from mcap_ros2.decoder import DecoderFactory as Ros2Decoders

from tiebot.io import messages as m
from tiebot.io.atomic import atomic_path

CONTRACT_VERSION = "1"
WORLD = "world"
CAMERA_FRAME = "camera_color_optical_frame"
MATCH_FIELDS = ("u0", "v0", "u1", "v1", "x0", "y0", "z0", "x1", "y1", "z1")


class RecordingError(ValueError):
    """A recording is unreadable or breaks the contract. The message names file, topic, frame."""


@dataclass(frozen=True)
class Topics:
    """Topic names. ``None`` for colour/depth/calibration means: find them by name."""

    color: str | None = None
    depth: str | None = None
    calibration: str | None = None
    camera_pose: str = "/tf"
    mask: str = "/tie/mask"
    points: str = "/tie/points"
    matches: str = "/tie/matches"
    keypoints: str = "/tie/keypoints"
    mesh: str = "/tie/mesh"
    mesh_gt: str = "/tie/mesh_gt"
    mask_gt: str = "/tie/mask_gt"
    uv_gt: str = "/tie/uv_gt"


DEFAULT_TOPICS = Topics(color="/camera/color", depth="/camera/depth", calibration="/camera/calibration")


@dataclass
class Calibration:
    """Pinhole intrinsics of the colour camera (depth is registered to colour).

    Attributes:
        K: (3, 3) camera matrix, pixels.
        width, height: image size, pixels.
        D: plumb_bob distortion (k1, k2, t1, t2, k3).
        frame_id: the optical frame (x right, y down, z forward).
    """

    K: np.ndarray
    width: int
    height: int
    D: np.ndarray = field(default_factory=lambda: np.zeros(5))
    frame_id: str = CAMERA_FRAME


@dataclass
class Frame:
    """One time step. Optional annotations are ``None`` where absent.

    Attributes:
        index: position in the recording, from 0.
        t_ns: timestamp, ns.
        color: (H, W, 3) uint8 RGB.
        depth: (H, W) float32 metres along the optical axis; NaN = no reading.
        camera_pose: (4, 4) pose of the camera optical frame in ``world``.
        mask: (H, W) bool cloth mask.
        points: (N, 3) float32 segmented cloud in ``world``; ``point_colors`` (N, 3) uint8.
        matches: (M, 10) float32 rows ``u0 v0 u1 v1 x0 y0 z0 x1 y1 z1``: pixel in frame t-1,
            pixel in frame t, and both lifted to ``world``.
        keypoints: (K, 4, 4) oriented keypoint poses in ``world``.
        mesh, mesh_gt: ((V, 3) vertices in ``world``, (F, 3) faces).
        mask_gt: (H, W) bool, the true visible cloth pixels (synthetic recordings).
        uv_gt: (H, W, 2) float32, the true material coordinate of each cloth pixel, NaN
            elsewhere (synthetic recordings).
    """

    index: int
    t_ns: int
    color: np.ndarray
    depth: np.ndarray
    camera_pose: np.ndarray | None = None
    mask: np.ndarray | None = None
    points: np.ndarray | None = None
    point_colors: np.ndarray | None = None
    matches: np.ndarray | None = None
    keypoints: np.ndarray | None = None
    mesh: tuple[np.ndarray, np.ndarray] | None = None
    mesh_gt: tuple[np.ndarray, np.ndarray] | None = None
    mask_gt: np.ndarray | None = None
    uv_gt: np.ndarray | None = None


@dataclass
class Recording:
    path: Path
    calibration: Calibration
    frames: list[Frame]
    metadata: dict[str, dict[str, str]]
    topics: Topics

    def __len__(self) -> int:
        return len(self.frames)

    @property
    def phases(self) -> list[int]:
        """Frame indices where each phase (subgoal segment) starts, if recorded."""
        raw = self.metadata.get("tiebot", {}).get("phase_starts")
        return json.loads(raw) if raw else []


# --- writing ---------------------------------------------------------------------------------


class RecordingWriter:
    """Stream frames into a contract MCAP file, atomically (renamed into place on close).

    Example:
        >>> with RecordingWriter("demo.mcap", calib, metadata={"tiebot": {"case": "knot"}}) as w:
        ...     w.write(frame)
    """

    def __init__(
        self,
        path: str | Path,
        calibration: Calibration,
        metadata: dict[str, dict[str, str]] | None = None,
        topics: Topics = DEFAULT_TOPICS,
    ):
        self.path = Path(path)
        self.calibration = calibration
        self.topics = topics
        self._metadata = {"tiebot": {"contract_version": CONTRACT_VERSION}}
        for k, v in (metadata or {}).items():
            self._metadata.setdefault(k, {}).update({kk: str(vv) for kk, vv in v.items()})
        self._ctx = atomic_path(self.path)
        self._tmp = self._ctx.__enter__()
        self._fh = open(self._tmp, "wb")
        # Fixed library string and explicit log times keep the bytes identical across runs.
        self._mcap = McapWriter(self._fh, compression=CompressionType.ZSTD)
        self._mcap.start(profile="", library="tiebot")
        self._channels: dict[str, int] = {}
        self._schemas: dict[str, int] = {}
        self._closed = False

    def _write(self, topic: str, msg, t_ns: int) -> None:
        name = type(msg).DESCRIPTOR.full_name
        if topic not in self._channels:
            if name not in self._schemas:
                self._schemas[name] = register_schema(self._mcap, type(msg))
            self._channels[topic] = self._mcap.register_channel(
                topic=topic, message_encoding="protobuf", schema_id=self._schemas[name]
            )
        self._mcap.add_message(
            channel_id=self._channels[topic], log_time=t_ns, publish_time=t_ns, data=msg.SerializeToString()
        )

    def write(self, frame: Frame) -> None:
        """Append one frame; its colour and depth must match the calibration's size."""
        c, t = self.calibration, frame.t_ns
        for name, img in (("color", frame.color), ("depth", frame.depth)):
            if img.shape[:2] != (c.height, c.width):
                raise RecordingError(
                    f"{self.path}: frame {frame.index}: {name} is {img.shape[1]}x{img.shape[0]}, "
                    f"calibration is {c.width}x{c.height}"
                )
        tp = self.topics
        self._write(tp.calibration, m.calibration_msg(c.K, c.D, c.width, c.height, c.frame_id, t), t)
        if frame.camera_pose is not None:
            self._write(tp.camera_pose, m.transform_msg(frame.camera_pose, WORLD, c.frame_id, t), t)
        self._write(tp.color, m.image_msg(frame.color.astype(np.uint8), "rgb8", c.frame_id, t), t)
        self._write(tp.depth, m.image_msg(frame.depth.astype("<f4"), "32FC1", c.frame_id, t), t)
        for topic, mask in ((tp.mask, frame.mask), (tp.mask_gt, frame.mask_gt)):
            if mask is not None:
                self._write(topic, m.image_msg(mask.astype(np.uint8) * 255, "mono8", c.frame_id, t), t)
        if frame.uv_gt is not None:
            self._write(tp.uv_gt, m.image_msg(frame.uv_gt.astype("<f4"), "32FC2", c.frame_id, t), t)
        if frame.points is not None:
            p = np.asarray(frame.points, np.float32).reshape(-1, 3)
            cols = {"x": p[:, 0], "y": p[:, 1], "z": p[:, 2]}
            self._write(tp.points, m.float_cloud_msg(cols, WORLD, t, frame.point_colors), t)
        if frame.matches is not None:
            mt = np.asarray(frame.matches, np.float32).reshape(-1, len(MATCH_FIELDS))
            self._write(tp.matches, m.float_cloud_msg(dict(zip(MATCH_FIELDS, mt.T)), WORLD, t), t)
        if frame.keypoints is not None:
            self._write(tp.keypoints, m.poses_msg(np.asarray(frame.keypoints), WORLD, t), t)
        if frame.mesh is not None:
            self._write(tp.mesh, m.mesh_msg(*frame.mesh, "tie", WORLD, t, (0.9, 0.6, 0.1, 1.0)), t)
        if frame.mesh_gt is not None:
            self._write(tp.mesh_gt, m.mesh_msg(*frame.mesh_gt, "tie_gt", WORLD, t, (0.1, 0.8, 0.3, 1.0)), t)

    def add_metadata(self, name: str, values: dict[str, str]) -> None:
        """Add (or extend) a metadata record; written when the file is closed."""
        self._metadata.setdefault(name, {}).update({k: str(v) for k, v in values.items()})

    def close(self) -> None:
        if self._closed:
            return
        for name in sorted(self._metadata):
            self._mcap.add_metadata(name, dict(sorted(self._metadata[name].items())))
        self._mcap.finish()
        self._fh.close()
        self._closed = True
        self._ctx.__exit__(None, None, None)

    def abort(self) -> None:
        """Drop the partial file; the target is left as it was."""
        if not self._closed:
            self._fh.close()
            self._closed = True
            self._ctx.__exit__(RuntimeError, RuntimeError("aborted"), None)

    def __enter__(self) -> RecordingWriter:
        return self

    def __exit__(self, exc_type, exc, tb) -> None:
        if exc_type is None:
            self.close()
        else:
            self.abort()


def write_recording(
    path: str | Path, calibration: Calibration, frames: Iterable[Frame], metadata=None, topics=DEFAULT_TOPICS
) -> None:
    """Write all ``frames`` to ``path`` (see :class:`RecordingWriter`)."""
    with RecordingWriter(path, calibration, metadata, topics) as w:
        for f in frames:
            w.write(f)


# --- reading ---------------------------------------------------------------------------------

_COLOR_SCHEMAS = {"foxglove.RawImage", "foxglove.CompressedImage", "sensor_msgs/msg/Image", "sensor_msgs/msg/CompressedImage"}
_DEPTH_SCHEMAS = {"foxglove.RawImage", "sensor_msgs/msg/Image"}
_CALIB_SCHEMAS = {"foxglove.CameraCalibration", "sensor_msgs/msg/CameraInfo"}


def _pick(path: Path, role: str, given: str | None, channels: dict[str, str], schemas: set[str], hints, avoid=()):
    """Choose the topic playing ``role``: the given name, else the one whose name fits."""
    if given is not None:
        if given not in channels:
            raise RecordingError(f"{path}: {role} topic '{given}' not found; topics present: {sorted(channels)}")
        return given
    cands = [t for t, s in channels.items() if s in schemas]
    named = [t for t in cands if any(h in t.lower() for h in hints) and not any(a in t.lower() for a in avoid)]
    if len(named) == 1:
        return named[0]
    if not named:
        raise RecordingError(
            f"{path}: no {role} topic found (looked for {'/'.join(schemas)} topics named like {hints}); "
            f"topics present: {sorted(channels)}"
        )
    raise RecordingError(f"{path}: several {role} topics {named}; name one in params (recording.topics.{role})")


def _open_messages(path: Path):
    """All messages as (topic, schema name, log_time, decoded), checking the file first."""
    if not path.exists():
        raise RecordingError(f"{path}: recording not found")
    with open(path, "rb") as fh:
        head = fh.read(8)
    if head != b"\x89MCAP0\r\n":
        raise RecordingError(f"{path}: not an MCAP file (bad magic bytes {head!r})")
    try:
        fh = open(path, "rb")
        reader = make_reader(fh, decoder_factories=[ProtobufDecoders(), Ros2Decoders()])
        summary = reader.get_summary()
        if summary is None:
            raise RecordingError(f"{path}: MCAP file has no summary section (truncated or still being written)")
        channels = {c.topic: summary.schemas[c.schema_id].name for c in summary.channels.values()}
        metadata = {md.name: dict(md.metadata) for md in reader.iter_metadata()}
        return fh, reader, channels, metadata
    except RecordingError:
        fh.close()
        raise
    except (McapError, EOFError, ValueError, OSError, KeyError, Exception) as exc:  # noqa: BLE001 - mcap raises many
        fh.close()
        raise RecordingError(f"{path}: not a readable MCAP file, likely truncated ({type(exc).__name__}: {exc})") from None


def _header_ns(msg, log_time: int) -> int:
    if hasattr(msg, "header"):
        return m.stamp_ns(msg.header.stamp)
    if hasattr(msg, "timestamp") and msg.HasField("timestamp"):
        return m.stamp_ns(msg.timestamp)
    return log_time


def _calibration(path: Path, topic: str, msg) -> Calibration:
    K = np.asarray(getattr(msg, "K", None) or getattr(msg, "k", None) or [], dtype=np.float64)
    if K.size != 9:
        raise RecordingError(f"{path}: topic '{topic}': calibration K has {K.size} entries, expected 9")
    D = np.asarray(getattr(msg, "D", None) or getattr(msg, "d", None) or np.zeros(5), dtype=np.float64)
    return Calibration(K=K.reshape(3, 3), width=int(msg.width), height=int(msg.height), D=D, frame_id=msg.header.frame_id if hasattr(msg, "header") else msg.frame_id)


def _check_calibration(path: Path, topic: str, color_topic: str, c: Calibration, w: int, h: int) -> None:
    if (c.width, c.height) != (w, h):
        raise RecordingError(
            f"{path}: topic '{topic}': calibration is for {c.width}x{c.height} but images on '{color_topic}' are {w}x{h}"
        )
    fx, fy, cx, cy = c.K[0, 0], c.K[1, 1], c.K[0, 2], c.K[1, 2]
    if not (fx > 0 and fy > 0):
        raise RecordingError(f"{path}: topic '{topic}': focal lengths must be positive, got fx={fx}, fy={fy}")
    if not (0 <= cx < w and 0 <= cy < h):
        raise RecordingError(f"{path}: topic '{topic}': principal point ({cx}, {cy}) lies outside the {w}x{h} image")


def read_recording(
    path: str | Path,
    topics: Topics = Topics(),
    sync_tolerance_ns: int = 20_000_000,
    max_frames: int | None = None,
) -> Recording:
    """Read and validate a recording (tiebot's own MCAP or a ROS 2 bag in MCAP).

    Colour frames define the time steps; the depth image with the nearest header stamp
    (within ``sync_tolerance_ns``) is paired with each. Optional annotation topics are
    attached to the frame with the same log time.

    Raises:
        RecordingError: naming the file, and where it applies the topic and frame.
    """
    path = Path(path)
    fh, reader, channels, metadata = _open_messages(path)
    try:
        t_col = _pick(path, "color", topics.color, channels, _COLOR_SCHEMAS, ("color", "rgb", "image"), ("depth",))
        t_dep = _pick(path, "depth", topics.depth, channels, _DEPTH_SCHEMAS, ("depth",))
        t_cal = _pick(path, "calibration", topics.calibration, channels, _CALIB_SCHEMAS, ("calib", "camera_info", "color", "rgb"), ("depth",))
        resolved = replace(topics, color=t_col, depth=t_dep, calibration=t_cal)
        optional = {
            getattr(resolved, f.name): f.name
            for f in fields(Topics)
            if f.name not in ("color", "depth", "calibration") and getattr(resolved, f.name) in channels
        }
        wanted = [t_col, t_dep, t_cal, *optional]
        colors, depths, calib, extras = [], [], None, {}
        try:
            for schema, channel, message, decoded in reader.iter_decoded_messages(topics=wanted, log_time_order=True):
                topic = channel.topic
                if topic == t_col:
                    colors.append((_header_ns(decoded, message.log_time), message.log_time, decoded))
                elif topic == t_dep:
                    depths.append((_header_ns(decoded, message.log_time), decoded))
                elif topic == t_cal:
                    if calib is None:
                        calib = _calibration(path, topic, decoded)
                else:
                    extras[(optional[topic], message.log_time)] = decoded
                if max_frames is not None and len(colors) > max_frames and len(depths) > max_frames:
                    break
        except RecordingError:
            raise
        except Exception as exc:  # noqa: BLE001 - decoding errors of any library
            raise RecordingError(f"{path}: could not decode messages, likely truncated ({type(exc).__name__}: {exc})") from None
    finally:
        fh.close()
    if not colors:
        raise RecordingError(f"{path}: topic '{t_col}' has no messages")
    if not depths:
        raise RecordingError(f"{path}: topic '{t_dep}' has no messages")
    if calib is None:
        raise RecordingError(f"{path}: topic '{t_cal}' has no messages")
    if max_frames is not None:
        colors = colors[:max_frames]
    dstamps = np.array([d[0] for d in depths], dtype=np.int64)
    frames: list[Frame] = []
    for i, (t_ns, log_t, cmsg) in enumerate(colors):
        try:
            color = m.decode_color(cmsg)
        except ValueError as exc:
            raise RecordingError(f"{path}: topic '{t_col}', frame {i}: {exc}") from None
        j = int(np.abs(dstamps - t_ns).argmin())
        if abs(int(dstamps[j]) - t_ns) > sync_tolerance_ns:
            raise RecordingError(
                f"{path}: topic '{t_dep}', frame {i}: no depth image within {sync_tolerance_ns / 1e6:.0f} ms of the colour stamp"
            )
        try:
            depth = m.decode_depth(depths[j][1])
        except ValueError as exc:
            raise RecordingError(f"{path}: topic '{t_dep}', frame {i}: {exc}") from None
        if color.shape[:2] != depth.shape:
            raise RecordingError(
                f"{path}: frame {i}: colour on '{t_col}' is {color.shape[1]}x{color.shape[0]} but depth on "
                f"'{t_dep}' is {depth.shape[1]}x{depth.shape[0]}"
            )
        if i == 0:
            _check_calibration(path, t_cal, t_col, calib, color.shape[1], color.shape[0])
        if not np.isfinite(depth).any():
            raise RecordingError(f"{path}: topic '{t_dep}', frame {i}: depth has no valid pixel (all NaN or zero)")
        frame = Frame(index=i, t_ns=t_ns, color=color, depth=depth)
        _attach(path, frame, {k: v for (k, lt), v in extras.items() if lt == log_t}, resolved)
        frames.append(frame)
    return Recording(path=path, calibration=calib, frames=frames, metadata=metadata, topics=resolved)


def _attach(path: Path, frame: Frame, found: dict, topics: Topics) -> None:
    try:
        if "camera_pose" in found:
            tf = found["camera_pose"]
            frame.camera_pose = m.pose_to_matrix(tf.translation, tf.rotation)
        if "mask" in found:
            frame.mask = m.decode_mask(found["mask"])
        if "points" in found:
            c = m.decode_cloud(found["points"])
            frame.points = np.stack([c["x"], c["y"], c["z"]], axis=1)
            if "red" in c:
                frame.point_colors = np.stack([c["red"], c["green"], c["blue"]], axis=1)
        if "matches" in found:
            c = m.decode_cloud(found["matches"])
            frame.matches = np.stack([c[k] for k in MATCH_FIELDS], axis=1)
        if "keypoints" in found:
            frame.keypoints = m.decode_poses(found["keypoints"])
        if "mesh" in found:
            frame.mesh = m.decode_mesh(found["mesh"])
        if "mesh_gt" in found:
            frame.mesh_gt = m.decode_mesh(found["mesh_gt"])
        if "mask_gt" in found:
            frame.mask_gt = m.decode_mask(found["mask_gt"])
        if "uv_gt" in found:
            frame.uv_gt = m.decode_float_image(found["uv_gt"], channels=2)
    except (ValueError, KeyError) as exc:
        raise RecordingError(f"{path}: frame {frame.index}: bad annotation ({exc})") from None
