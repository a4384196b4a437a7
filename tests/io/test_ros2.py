import numpy as np
import pytest

from tiebot.io.recording import RecordingError, Topics, read_recording
from tiebot.io.ros2 import write_ros2_bag


def _frames(calib, n=4):
    rng = np.random.default_rng(1)
    out = []
    for i in range(n):
        rgb = rng.integers(0, 256, (calib.height, calib.width, 3), dtype=np.uint8)
        depth = np.round(rng.uniform(0.6, 1.4, (calib.height, calib.width)), 3).astype(np.float32)
        depth[:2, :2] = np.nan  # no reading → 0 mm in the bag
        out.append((1_700_000_000_000_000_000 + i * 33_333_333, rgb, depth))
    return out


def test_ros2_bag_image_and_camera_info_are_read(tmp_path, calib):
    frames = _frames(calib)
    bag = tmp_path / "bag.mcap"
    # Real drivers stamp depth a few ms apart from colour: readers must pair by nearest stamp.
    write_ros2_bag(bag, calib, frames, depth_offset_ns=4_000_000)
    rec = read_recording(bag)
    assert rec.topics.color == "/camera/color/image_raw"
    assert rec.topics.depth == "/camera/aligned_depth_to_color/image_raw"
    assert rec.topics.calibration == "/camera/color/camera_info"
    assert len(rec) == 4 and np.allclose(rec.calibration.K, calib.K)
    for (t, rgb, depth), f in zip(frames, rec.frames):
        assert f.t_ns == t
        assert np.array_equal(f.color, rgb)
        assert np.allclose(f.depth, depth, atol=5e-4, equal_nan=True)  # 16UC1 millimetres
        assert np.isnan(f.depth[0, 0])


def test_ros2_bag_explicit_topics_and_sync_tolerance(tmp_path, calib):
    bag = tmp_path / "bag.mcap"
    write_ros2_bag(bag, calib, _frames(calib, 2), color_topic="/a", depth_topic="/b", info_topic="/c", depth_offset_ns=50_000_000)
    with pytest.raises(RecordingError, match="no color topic found"):
        read_recording(bag)
    with pytest.raises(RecordingError, match=r"topic '/b', frame 0: no depth image within 20 ms"):
        read_recording(bag, Topics(color="/a", depth="/b", calibration="/c"))
    rec = read_recording(bag, Topics(color="/a", depth="/b", calibration="/c"), sync_tolerance_ns=60_000_000)
    assert len(rec) == 2
