import pytest
import yaml

from tiebot.config import ConfigError, load, resolve
from tests.conftest import ROOT


def test_params_yaml_loads_both_profiles():
    raw = yaml.safe_load((ROOT / "params.yaml").read_text())
    cpu = resolve(raw)
    paper = resolve({**raw, "profile": "paper"})
    assert cpu.profile == "cpu" and paper.profile == "paper"
    assert paper.template.tie.rows > cpu.template.tie.rows
    assert paper.template.tie.length == cpu.template.tie.length  # untouched keys survive the merge


def test_unknown_key_names_itself():
    with pytest.raises(ConfigError, match=r"template\.tie\.lenght"):
        resolve({"template": {"tie": {"lenght": 1.0}}})


def test_bad_value_names_key_and_value():
    with pytest.raises(ConfigError, match=r"template\.tie\.cols.*odd"):
        resolve({"template": {"tie": {"cols": 4}}})
    with pytest.raises(ConfigError, match=r"camera\.fx"):
        resolve({"camera": {"fx": -1}})


def test_typo_inside_an_unselected_profile_fails():
    with pytest.raises(ConfigError, match=r"(?s)profile .paper.*render\.texture_sise"):
        resolve({"profiles": {"paper": {"render": {"texture_sise": 9}}}})


def test_unknown_profile_and_missing_file(tmp_path):
    with pytest.raises(ConfigError, match="profile 'huge' is not defined"):
        resolve({"profile": "huge"})
    with pytest.raises(ConfigError, match="not found"):
        load(tmp_path / "nope.yaml")
    bad = tmp_path / "bad.yaml"
    bad.write_text("camera: [unclosed")
    with pytest.raises(ConfigError, match="not valid YAML"):
        load(bad)


def test_segment_hfm_overrides_merge_deeply_and_fail_at_load():
    seg = {"case": "knot", "index": 1, "prev": "knot-0"}
    base = {"hfm": {"hand": {"hold_radius": 0.03, "seen_distance": 0.02}}}
    cfg = resolve({"mesh_sequence": {**base, "segments": {"knot-1": {**seg, "hfm": {"settle_steps": 7, "hand": {"hold_radius": 0.05}}}}}})
    hfm = cfg.mesh_sequence.segment_hfm("knot-1")
    # The override changes its own keys only: the other hand setting stays as hfm.hand has it.
    assert hfm.settle_steps == 7 and hfm.hand.hold_radius == 0.05 and hfm.hand.seen_distance == 0.02
    assert cfg.mesh_sequence.segment_hfm("knot-0").hand.hold_radius == 0.03  # no overrides
    with pytest.raises(ConfigError, match=r"segments\.knot-1\.hfm.*hand.*hold_radus"):
        resolve({"mesh_sequence": {"segments": {"knot-1": {**seg, "hfm": {"hand": {"hold_radus": 0.05}}}}}})


def test_default_camera_is_the_demo_camera():
    # Config() without params.yaml gets the camera the demo uses (800 x 600, 75 x 59 degrees).
    raw = yaml.safe_load((ROOT / "params.yaml").read_text())
    assert resolve({}).camera == resolve(raw).camera


def test_vote_axes_without_the_vote_head_fail_at_load():
    with pytest.raises(ConfigError, match=r"keypoints\.decode\.axes 'vote' needs keypoints\.net\.votes"):
        resolve({"keypoints": {"net": {"votes": False}, "decode": {"axes": "vote"}}})
    assert resolve({"keypoints": {"net": {"votes": True}, "decode": {"axes": "vote"}}}).keypoints.net.votes
