"""Writing ROS 2 bags (MCAP, cdr) of RGB-D frames: ``sensor_msgs/msg/Image`` + ``CameraInfo``.

A user with a real camera records a ROS 2 bag in MCAP; :func:`tiebot.io.recording.read_recording`
reads it directly. This writer produces the same layout (e.g. to convert another data set, or
in tests), with the message definitions a ROS 2 Jazzy ``ros2 bag record`` stores.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from mcap_ros2.writer import Writer

from tiebot.io.atomic import atomic_path
from tiebot.io.recording import Calibration

_HEADER = """================================================================================
MSG: std_msgs/Header
builtin_interfaces/Time stamp
string frame_id
================================================================================
MSG: builtin_interfaces/Time
int32 sec
uint32 nanosec"""

IMAGE_MSGDEF = f"""std_msgs/Header header
uint32 height
uint32 width
string encoding
uint8 is_bigendian
uint32 step
uint8[] data
{_HEADER}"""

CAMERA_INFO_MSGDEF = f"""std_msgs/Header header
uint32 height
uint32 width
string distortion_model
float64[] d
float64[9] k
float64[9] r
float64[12] p
uint32 binning_x
uint32 binning_y
sensor_msgs/RegionOfInterest roi
{_HEADER}
================================================================================
MSG: sensor_msgs/RegionOfInterest
uint32 x_offset
uint32 y_offset
uint32 height
uint32 width
bool do_rectify"""


def _header(t_ns: int, frame_id: str) -> dict:
    return {"stamp": {"sec": t_ns // 1_000_000_000, "nanosec": t_ns % 1_000_000_000}, "frame_id": frame_id}


def _image(img: np.ndarray, encoding: str, t_ns: int, frame_id: str) -> dict:
    img = np.ascontiguousarray(img)
    return {
        "header": _header(t_ns, frame_id),
        "height": img.shape[0],
        "width": img.shape[1],
        "encoding": encoding,
        "is_bigendian": 0,
        "step": img.strides[0],
        "data": img.tobytes(),
    }


def write_ros2_bag(
    path: str | Path,
    calibration: Calibration,
    frames: list[tuple[int, np.ndarray, np.ndarray]],
    color_topic: str = "/camera/color/image_raw",
    depth_topic: str = "/camera/aligned_depth_to_color/image_raw",
    info_topic: str = "/camera/color/camera_info",
    depth_offset_ns: int = 0,
) -> None:
    """Write (t_ns, rgb uint8, depth metres) frames as a ROS 2 bag; depth as ``16UC1`` mm.

    ``depth_offset_ns`` shifts depth stamps, as real drivers do, to exercise synchronisation.
    """
    c = calibration
    P = np.zeros((3, 4))
    P[:, :3] = c.K
    with atomic_path(path) as tmp, open(tmp, "wb") as fh:
        w = Writer(fh)
        img_s = w.register_msgdef("sensor_msgs/msg/Image", IMAGE_MSGDEF)
        info_s = w.register_msgdef("sensor_msgs/msg/CameraInfo", CAMERA_INFO_MSGDEF)
        for t_ns, rgb, depth in frames:
            info = {
                "header": _header(t_ns, c.frame_id),
                "height": c.height,
                "width": c.width,
                "distortion_model": "plumb_bob",
                "d": [float(x) for x in c.D],
                "k": [float(x) for x in np.asarray(c.K).ravel()],
                "r": [1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0],
                "p": [float(x) for x in P.ravel()],
                "binning_x": 0,
                "binning_y": 0,
                "roi": {"x_offset": 0, "y_offset": 0, "height": 0, "width": 0, "do_rectify": False},
            }
            mm = np.where(np.isfinite(depth), np.round(depth * 1000.0), 0).astype("<u2")
            td = t_ns + depth_offset_ns
            w.write_message(info_topic, info_s, info, log_time=t_ns)
            w.write_message(color_topic, img_s, _image(rgb, "rgb8", t_ns, c.frame_id), log_time=t_ns)
            w.write_message(depth_topic, img_s, _image(mm, "16UC1", td, c.frame_id), log_time=td)
        w.finish()
