"""Conversions between numpy arrays and Foxglove protobuf messages.

Only this module knows the wire layout; :mod:`tiebot.io.recording` composes frames from it.
"""

from __future__ import annotations

import cv2
import numpy as np
from foxglove_schemas_protobuf.CameraCalibration_pb2 import CameraCalibration
from foxglove_schemas_protobuf.Color_pb2 import Color
from foxglove_schemas_protobuf.FrameTransform_pb2 import FrameTransform
from foxglove_schemas_protobuf.PackedElementField_pb2 import PackedElementField
from foxglove_schemas_protobuf.Point3_pb2 import Point3
from foxglove_schemas_protobuf.PointCloud_pb2 import PointCloud
from foxglove_schemas_protobuf.Pose_pb2 import Pose
from foxglove_schemas_protobuf.PosesInFrame_pb2 import PosesInFrame
from foxglove_schemas_protobuf.Quaternion_pb2 import Quaternion
from foxglove_schemas_protobuf.RawImage_pb2 import RawImage
from foxglove_schemas_protobuf.SceneEntity_pb2 import SceneEntity
from foxglove_schemas_protobuf.SceneUpdate_pb2 import SceneUpdate
from foxglove_schemas_protobuf.TriangleListPrimitive_pb2 import TriangleListPrimitive
from foxglove_schemas_protobuf.Vector3_pb2 import Vector3
from google.protobuf.timestamp_pb2 import Timestamp
from scipy.spatial.transform import Rotation

F32 = PackedElementField.FLOAT32
U8 = PackedElementField.UINT8

COLOR_ENCODINGS = {"rgb8": 3, "bgr8": 3, "rgba8": 4, "bgra8": 4, "mono8": 1}
DEPTH_ENCODINGS = {"32FC1": np.dtype("<f4"), "16UC1": np.dtype("<u2")}


def stamp(ns: int) -> Timestamp:
    return Timestamp(seconds=ns // 1_000_000_000, nanos=ns % 1_000_000_000)


def stamp_ns(ts) -> int:
    """Nanoseconds of a protobuf Timestamp or a ROS 2 builtin_interfaces/Time."""
    if hasattr(ts, "seconds"):
        return int(ts.seconds) * 1_000_000_000 + int(ts.nanos)
    return int(ts.sec) * 1_000_000_000 + int(ts.nanosec)


# --- images ---------------------------------------------------------------------------------


def image_msg(img: np.ndarray, encoding: str, frame_id: str, t_ns: int) -> RawImage:
    img = np.ascontiguousarray(img)
    h, w = img.shape[:2]
    return RawImage(
        timestamp=stamp(t_ns),
        frame_id=frame_id,
        width=w,
        height=h,
        encoding=encoding,
        step=img.strides[0],
        data=img.tobytes(),
    )


def _rows(data: bytes, height: int, step: int, row_bytes: int) -> np.ndarray:
    buf = np.frombuffer(data, dtype=np.uint8)
    if len(buf) < height * step or step < row_bytes:
        raise ValueError(f"image data holds {len(buf)} bytes, expected {height} rows of step {step} >= {row_bytes}")
    return buf[: height * step].reshape(height, step)[:, :row_bytes]


def decode_color(msg) -> np.ndarray:
    """RGB uint8 (H, W, 3) from a RawImage / sensor_msgs Image / (Foxglove or ROS) CompressedImage."""
    if hasattr(msg, "format"):  # compressed
        arr = cv2.imdecode(np.frombuffer(bytes(msg.data), np.uint8), cv2.IMREAD_COLOR)
        if arr is None:
            raise ValueError(f"compressed image (format {msg.format!r}) could not be decoded")
        return cv2.cvtColor(arr, cv2.COLOR_BGR2RGB)
    enc = msg.encoding
    if enc not in COLOR_ENCODINGS:
        raise ValueError(f"colour encoding {enc!r} is not supported (use one of {sorted(COLOR_ENCODINGS)})")
    c = COLOR_ENCODINGS[enc]
    px = _rows(bytes(msg.data), msg.height, msg.step, msg.width * c).reshape(msg.height, msg.width, c)
    if enc == "mono8":
        return np.repeat(px, 3, axis=2)
    if enc.startswith("bgr"):
        px = px[..., [2, 1, 0]]
    return np.ascontiguousarray(px[..., :3])


def decode_depth(msg) -> np.ndarray:
    """Depth in metres, float32 (H, W); NaN where the sensor has no reading (0 in 16UC1)."""
    enc = msg.encoding
    if enc not in DEPTH_ENCODINGS:
        raise ValueError(f"depth encoding {enc!r} is not supported (use 32FC1 metres or 16UC1 millimetres)")
    dt = DEPTH_ENCODINGS[enc]
    if getattr(msg, "is_bigendian", 0):
        dt = dt.newbyteorder(">")
    raw = _rows(bytes(msg.data), msg.height, msg.step, msg.width * dt.itemsize)
    d = np.ascontiguousarray(raw).view(dt).reshape(msg.height, msg.width)
    if enc == "16UC1":
        out = d.astype(np.float32) / 1000.0
        out[d == 0] = np.nan
        return out
    out = d.astype(np.float32)
    out[out <= 0] = np.nan
    return out


def decode_float_image(msg, channels: int) -> np.ndarray:
    """(H, W, channels) float32 from a ``32FC<channels>`` RawImage."""
    if msg.encoding != f"32FC{channels}":
        raise ValueError(f"image encoding {msg.encoding!r}, expected 32FC{channels}")
    raw = _rows(bytes(msg.data), msg.height, msg.step, msg.width * 4 * channels)
    return np.ascontiguousarray(raw).view("<f4").reshape(msg.height, msg.width, channels).astype(np.float32)


def decode_mask(msg) -> np.ndarray:
    m = _rows(bytes(msg.data), msg.height, msg.step, msg.width).reshape(msg.height, msg.width)
    return m > 127


# --- camera ----------------------------------------------------------------------------------


def calibration_msg(K: np.ndarray, D: np.ndarray, width: int, height: int, frame_id: str, t_ns: int):
    P = np.zeros((3, 4))
    P[:, :3] = K
    return CameraCalibration(
        timestamp=stamp(t_ns),
        frame_id=frame_id,
        width=width,
        height=height,
        distortion_model="plumb_bob",
        D=list(map(float, D)),
        K=list(map(float, np.asarray(K).ravel())),
        R=[1.0, 0, 0, 0, 1.0, 0, 0, 0, 1.0],
        P=list(map(float, P.ravel())),
    )


def transform_msg(T: np.ndarray, parent: str, child: str, t_ns: int) -> FrameTransform:
    """``T`` maps child-frame coordinates into the parent frame (a pose of child in parent)."""
    q = Rotation.from_matrix(T[:3, :3]).as_quat()  # x, y, z, w
    return FrameTransform(
        timestamp=stamp(t_ns),
        parent_frame_id=parent,
        child_frame_id=child,
        translation=Vector3(x=T[0, 3], y=T[1, 3], z=T[2, 3]),
        rotation=Quaternion(x=q[0], y=q[1], z=q[2], w=q[3]),
    )


def pose_to_matrix(translation, rotation) -> np.ndarray:
    T = np.eye(4)
    T[:3, :3] = Rotation.from_quat([rotation.x, rotation.y, rotation.z, rotation.w]).as_matrix()
    T[:3, 3] = [translation.x, translation.y, translation.z]
    return T


# --- point clouds and matches ----------------------------------------------------------------


def float_cloud_msg(columns: dict[str, np.ndarray], frame_id: str, t_ns: int, rgb: np.ndarray | None = None):
    """PointCloud with float32 fields named by ``columns`` (each (N,)) and optional uint8 RGB."""
    names = list(columns)
    n = len(next(iter(columns.values()))) if columns else 0
    dt = [(k, "<f4") for k in names]
    if rgb is not None:
        dt += [("red", "u1"), ("green", "u1"), ("blue", "u1"), ("alpha", "u1")]
    arr = np.zeros(n, dtype=dt)
    for k in names:
        arr[k] = columns[k]
    if rgb is not None:
        arr["red"], arr["green"], arr["blue"] = np.asarray(rgb, np.uint8).T
        arr["alpha"] = 255
    fields = [
        PackedElementField(name=k, offset=arr.dtype.fields[k][1], type=F32 if arr.dtype[k].kind == "f" else U8)
        for k in arr.dtype.names
    ]
    return PointCloud(
        timestamp=stamp(t_ns),
        frame_id=frame_id,
        pose=Pose(orientation=Quaternion(w=1.0)),
        point_stride=arr.dtype.itemsize,
        fields=fields,
        data=arr.tobytes(),
    )


def decode_cloud(msg) -> dict[str, np.ndarray]:
    """Fields of a PointCloud as a dict of (N,) arrays (colours as uint8)."""
    kinds = {F32: "<f4", U8: "u1", PackedElementField.FLOAT64: "<f8"}
    dt = np.dtype(
        {
            "names": [f.name for f in msg.fields],
            "formats": [kinds[f.type] for f in msg.fields],
            "offsets": [f.offset for f in msg.fields],
            "itemsize": msg.point_stride,
        }
    )
    arr = np.frombuffer(msg.data, dtype=dt)
    return {k: np.array(arr[k]) for k in dt.names}


# --- keypoints -------------------------------------------------------------------------------


def poses_msg(poses: np.ndarray, frame_id: str, t_ns: int) -> PosesInFrame:
    out = []
    for T in poses:
        q = Rotation.from_matrix(T[:3, :3]).as_quat()
        out.append(
            Pose(
                position=Vector3(x=T[0, 3], y=T[1, 3], z=T[2, 3]),
                orientation=Quaternion(x=q[0], y=q[1], z=q[2], w=q[3]),
            )
        )
    return PosesInFrame(timestamp=stamp(t_ns), frame_id=frame_id, poses=out)


def decode_poses(msg) -> np.ndarray:
    return np.array([pose_to_matrix(p.position, p.orientation) for p in msg.poses]).reshape(-1, 4, 4)


# --- meshes ----------------------------------------------------------------------------------


def mesh_msg(
    vertices: np.ndarray, faces: np.ndarray, entity: str, frame_id: str, t_ns: int, rgba=(0.8, 0.2, 0.2, 1.0)
) -> SceneUpdate:
    """SceneUpdate with one entity holding the mesh as an indexed TriangleListPrimitive."""
    prim = TriangleListPrimitive(
        pose=Pose(orientation=Quaternion(w=1.0)),
        points=[Point3(x=float(x), y=float(y), z=float(z)) for x, y, z in vertices],
        color=Color(r=rgba[0], g=rgba[1], b=rgba[2], a=rgba[3]),
        indices=np.asarray(faces, dtype=np.int64).ravel().tolist(),
    )
    ent = SceneEntity(timestamp=stamp(t_ns), frame_id=frame_id, id=entity, triangles=[prim])
    return SceneUpdate(entities=[ent])


def decode_mesh(msg) -> tuple[np.ndarray, np.ndarray]:
    if not msg.entities or not msg.entities[0].triangles:
        raise ValueError("scene update holds no triangle list")
    prim = msg.entities[0].triangles[0]
    v = np.array([(p.x, p.y, p.z) for p in prim.points], dtype=np.float64).reshape(-1, 3)
    f = np.array(prim.indices, dtype=np.int64).reshape(-1, 3)
    return v, f
