import hashlib

import numpy as np
import pytest
from mcap.reader import make_reader
from mcap_protobuf.writer import Writer as ProtobufWriter

from tiebot.io import messages as m
from tiebot.io.recording import (
    DEFAULT_TOPICS,
    Calibration,
    RecordingError,
    RecordingWriter,
    Topics,
    read_recording,
    write_recording,
)
from tests.conftest import make_frames


def _same(a, b):
    return np.array_equal(a, b, equal_nan=True)


def test_round_trip_every_topic(tmp_path, calib):
    frames = make_frames(calib)
    path = tmp_path / "rec.mcap"
    write_recording(path, calib, frames, metadata={"tiebot": {"case": "unit", "phase_starts": "[0, 2]"}})
    rec = read_recording(path)
    assert len(rec) == len(frames) and rec.phases == [0, 2]
    assert rec.metadata["tiebot"]["case"] == "unit"
    assert np.allclose(rec.calibration.K, calib.K) and (rec.calibration.width, rec.calibration.height) == (160, 120)
    for a, b in zip(frames, rec.frames):
        assert a.t_ns == b.t_ns
        assert _same(a.color, b.color) and _same(a.depth, b.depth)
        assert np.array_equal(a.mask, b.mask) and np.array_equal(a.mask_gt, b.mask_gt)
        assert np.array_equal(a.uv_gt, b.uv_gt, equal_nan=True)
        assert np.allclose(a.camera_pose, b.camera_pose)
        assert np.array_equal(a.points, b.points) and np.array_equal(a.point_colors, b.point_colors)
        assert np.array_equal(a.matches, b.matches)
        assert np.allclose(a.keypoints, b.keypoints)
        for x, y in ((a.mesh, b.mesh), (a.mesh_gt, b.mesh_gt)):
            assert np.allclose(x[0], y[0]) and np.array_equal(x[1], y[1])


def test_written_bytes_are_deterministic(tmp_path, calib):
    digests = []
    for k in range(2):
        p = tmp_path / f"r{k}.mcap"
        write_recording(p, calib, make_frames(calib))
        digests.append(hashlib.sha256(p.read_bytes()).hexdigest())
    assert digests[0] == digests[1]


def test_plain_mcap_reader_sees_foxglove_schemas(tmp_path, calib):
    path = tmp_path / "rec.mcap"
    write_recording(path, calib, make_frames(calib, 1))
    with open(path, "rb") as fh:
        summary = make_reader(fh).get_summary()
    by_topic = {c.topic: summary.schemas[c.schema_id].name for c in summary.channels.values()}
    assert by_topic["/camera/color"] == "foxglove.RawImage"
    assert by_topic["/camera/depth"] == "foxglove.RawImage"
    assert by_topic["/camera/calibration"] == "foxglove.CameraCalibration"
    assert by_topic["/tf"] == "foxglove.FrameTransform"
    assert by_topic["/tie/points"] == "foxglove.PointCloud"
    assert by_topic["/tie/mesh_gt"] == "foxglove.SceneUpdate"
    assert by_topic["/tie/keypoints"] == "foxglove.PosesInFrame"
    assert by_topic["/tie/uv_gt"] == by_topic["/tie/mask_gt"] == "foxglove.RawImage"


def test_writer_is_atomic(tmp_path, calib):
    path = tmp_path / "rec.mcap"
    with pytest.raises(RuntimeError):
        with RecordingWriter(path, calib) as w:
            w.write(make_frames(calib, 1)[0])
            raise RuntimeError("killed mid-stage")
    assert not path.exists() and list(tmp_path.iterdir()) == []


def test_writer_refuses_wrong_image_size(tmp_path, calib):
    f = make_frames(calib, 1)[0]
    f.depth = f.depth[:, :100]
    with pytest.raises(RecordingError, match="frame 0: depth is 100x120, calibration is 160x120"):
        write_recording(tmp_path / "rec.mcap", calib, [f])


# --- bad input -----------------------------------------------------------------------------


def _craft(path, color_hw=(120, 160), depth_hw=(120, 160), calib_wh=(160, 120), K=None, depth=1.0, n=2):
    """A recording written by a third party, bypassing tiebot's own checks."""
    K = np.array([[300.0, 0, 79.5], [0, 300.0, 59.5], [0, 0, 1]]) if K is None else K
    with open(path, "wb") as fh:
        w = ProtobufWriter(fh)
        for i in range(n):
            t = i * 1000
            w.write_message("/camera/calibration", m.calibration_msg(K, np.zeros(5), *calib_wh, "cam", t), t, t)
            w.write_message("/camera/color", m.image_msg(np.zeros((*color_hw, 3), np.uint8), "rgb8", "cam", t), t, t)
            d = np.full(depth_hw, depth if i == n - 1 else 1.0, np.float32)
            w.write_message("/camera/depth", m.image_msg(d, "32FC1", "cam", t), t, t)
        w.finish()


def test_not_an_mcap_file(tmp_path):
    p = tmp_path / "notes.mcap"
    p.write_text("this is not a recording")
    with pytest.raises(RecordingError, match=r"notes\.mcap: not an MCAP file"):
        read_recording(p)


def test_missing_file(tmp_path):
    with pytest.raises(RecordingError, match="recording not found"):
        read_recording(tmp_path / "nope.mcap")


def test_truncated_file(tmp_path, calib):
    p = tmp_path / "rec.mcap"
    write_recording(p, calib, make_frames(calib))
    data = p.read_bytes()
    p.write_bytes(data[: len(data) // 2])
    with pytest.raises(RecordingError, match=r"rec\.mcap: .*truncated"):
        read_recording(p)


def test_missing_topic(tmp_path, calib):
    p = tmp_path / "rec.mcap"
    write_recording(p, calib, make_frames(calib, 1), topics=Topics(color="/camera/color", depth="/cam/other", calibration="/camera/calibration"))
    with pytest.raises(RecordingError, match=r"no depth topic found.*topics present: \[.*'/cam/other'"):
        read_recording(p)
    write_recording(p, calib, make_frames(calib, 1))
    with pytest.raises(RecordingError, match=r"depth topic '/kinect/depth' not found"):
        read_recording(p, Topics(depth="/kinect/depth"))


def test_color_depth_size_mismatch(tmp_path):
    p = tmp_path / "rec.mcap"
    _craft(p, depth_hw=(60, 80))
    with pytest.raises(RecordingError, match=r"frame 0: colour on '/camera/color' is 160x120 but depth on '/camera/depth' is 80x60"):
        read_recording(p)


@pytest.mark.parametrize("value", [0.0, np.nan])
def test_depth_all_invalid(tmp_path, value):
    p = tmp_path / "rec.mcap"
    _craft(p, depth=value, n=3)
    with pytest.raises(RecordingError, match=r"topic '/camera/depth', frame 2: depth has no valid pixel"):
        read_recording(p)


def test_calibration_size_does_not_fit(tmp_path):
    p = tmp_path / "rec.mcap"
    _craft(p, calib_wh=(640, 480))
    with pytest.raises(RecordingError, match=r"topic '/camera/calibration': calibration is for 640x480 but images on '/camera/color' are 160x120"):
        read_recording(p)


def test_calibration_principal_point_outside(tmp_path):
    p = tmp_path / "rec.mcap"
    _craft(p, K=np.array([[300.0, 0, 319.5], [0, 300.0, 59.5], [0, 0, 1]]))
    with pytest.raises(RecordingError, match=r"principal point \(319.5, 59.5\) lies outside the 160x120 image"):
        read_recording(p)


def test_calibration_bad_focal_length(tmp_path):
    p = tmp_path / "rec.mcap"
    _craft(p, K=np.array([[0.0, 0, 79.5], [0, 300.0, 59.5], [0, 0, 1]]))
    with pytest.raises(RecordingError, match="focal lengths must be positive"):
        read_recording(p)


def test_default_topics_are_the_contract():
    assert DEFAULT_TOPICS.color == "/camera/color" and DEFAULT_TOPICS.depth == "/camera/depth"
