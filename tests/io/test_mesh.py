import numpy as np
import pytest
import trimesh

from tiebot.io.mesh import MeshData, MeshFileError, read_ply, write_ply


def test_ply_round_trip_with_uv_side_and_indices(tmp_path):
    rng = np.random.default_rng(0)
    mesh = MeshData(
        vertices=rng.normal(size=(5, 3)),
        faces=np.array([[0, 1, 2], [2, 3, 4]]),
        uv=rng.uniform(size=(5, 2)),
        face_side=np.array([0, 1], np.uint8),
        indices={"keypoint": np.array([0, 4])},
        comments=["hello"],
    )
    p = tmp_path / "m.ply"
    write_ply(p, mesh)
    back = read_ply(p)
    assert np.array_equal(back.vertices, mesh.vertices)
    assert np.array_equal(back.faces, mesh.faces)
    assert np.allclose(back.uv, mesh.uv, atol=1e-7)
    assert np.array_equal(back.face_side, mesh.face_side)
    assert np.array_equal(back.indices["keypoint"], [0, 4]) and back.comments == ["hello"]
    # Other tools open it too.
    tm = trimesh.load(p, process=False)
    assert tm.vertices.shape == (5, 3) and tm.faces.shape == (2, 3)


def test_ply_errors(tmp_path):
    with pytest.raises(ValueError, match="faces must be"):
        write_ply(tmp_path / "x.ply", MeshData(np.zeros((3, 3)), np.array([[0, 1, 5]])))
    assert not (tmp_path / "x.ply").exists()
    with pytest.raises(MeshFileError, match="not found"):
        read_ply(tmp_path / "none.ply")
