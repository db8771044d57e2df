"""Robot config (`assets/zeno.toml`): the shipped file loads, bad files fail with clear errors."""

from __future__ import annotations

import tomllib

import pytest
from helpers.paths import ASSETS

from zeno_session.errors import InputError
from zeno_session.robot.config import JOINT_NAMES, load_robot_config, parse_robot_config
from zeno_session.trajectory import COLUMNS

SHIPPED = ASSETS / "zeno.toml"


def shipped_data() -> dict:
    return tomllib.loads(SHIPPED.read_text(encoding="utf-8"))


def test_shipped_config_has_nine_joints_unique_ids_and_groups():
    cfg = load_robot_config()
    assert cfg.source == str(SHIPPED)
    assert set(cfg.joints) == {*COLUMNS, "torso"} == set(JOINT_NAMES)
    ids = [j.id for j in cfg.joints.values()]
    assert len(set(ids)) == 9
    assert cfg.groups["right_arm"] == ("right_alpha", "right_beta", "right_gamma", "right_theta")
    assert cfg.groups["left_arm"] == ("left_alpha", "left_beta", "left_gamma", "left_theta")
    assert cfg.groups["torso"] == ("torso",)
    assert cfg.bus.baud == 1_000_000 and cfg.bus.return_delay_us == 500


def test_every_joint_limit_maps_inside_the_servo_range():
    for j in load_robot_config().joints.values():
        for deg in (j.min_deg, j.max_deg):
            assert 0.0 <= j.offset_deg + j.direction * deg <= 300.0


def test_joint_servo_mapping_round_trips_and_uses_offset_and_direction():
    cfg = load_robot_config()
    ra, la = cfg.joints["right_alpha"], cfg.joints["left_alpha"]
    # hand-computed from the shipped file: right_alpha offset 60 dir +1, left_alpha 240 dir -1
    assert ra.to_servo_deg(90.0) == 150.0
    assert la.to_servo_deg(90.0) == 150.0
    assert la.to_servo_deg(0.0) == 240.0
    assert ra.clamp(500.0) == ra.max_deg and ra.clamp(-500.0) == ra.min_deg


@pytest.mark.parametrize("deg", [-20.0, 0.0, 33.3, 170.0])
@pytest.mark.parametrize("joint", ["right_alpha", "left_alpha"])
def test_joint_to_servo_and_back_is_the_identity(joint, deg):
    j = load_robot_config().joints[joint]
    assert j.to_joint_deg(j.to_servo_deg(deg)) == pytest.approx(deg)


def test_missing_file_and_bad_toml(tmp_path):
    with pytest.raises(InputError) as e:
        load_robot_config(tmp_path / "nope.toml")
    assert "no such" in e.value.message and e.value.source.endswith("nope.toml")
    bad = tmp_path / "bad.toml"
    bad.write_text("[bus\nbaud = 1", encoding="utf-8")
    with pytest.raises(InputError, match="not valid TOML"):
        load_robot_config(bad)
    with pytest.raises(InputError, match="directory"):
        load_robot_config(tmp_path)


def _fails(data: dict, match: str) -> None:
    with pytest.raises(InputError, match=match) as e:
        parse_robot_config(data, "robot.toml")
    assert e.value.source == "robot.toml"


def test_unknown_keys_are_rejected():
    d = shipped_data()
    d["joints"]["right_beta"]["ofset_deg"] = 3
    _fails(d, r"\[joints.right_beta\]: unknown key\(s\) ofset_deg")
    d = shipped_data()
    d["bus"]["speed"] = 1
    _fails(d, r"\[bus\]: unknown key\(s\) speed")
    d = shipped_data()
    d["servos"] = {}
    _fails(d, "unknown section")
    d = shipped_data()
    d["joints"]["right_elbow"] = d["joints"].pop("right_theta")
    _fails(d, "unknown joint 'right_elbow'")


def test_duplicate_ids_are_rejected():
    d = shipped_data()
    d["joints"]["left_theta"]["id"] = d["joints"]["right_alpha"]["id"]
    _fails(d, "duplicate servo id 1 .right_alpha and left_theta")


def test_limits_outside_the_servo_range_are_rejected():
    d = shipped_data()
    d["joints"]["torso"]["max_deg"] = 160.0  # 150 + 160 = 310 > 300
    _fails(d, r"max_deg 160° maps to servo 310°")
    d = shipped_data()
    d["joints"]["left_alpha"]["max_deg"] = 250.0  # 240 - 250 = -10 < 0
    _fails(d, r"left_alpha.*max_deg 250° maps to servo -10°")


@pytest.mark.parametrize("key,value,match", [
    ("direction", 2, "direction must be 1 or -1"),
    ("direction", True, "direction must be 1 or -1"),
    ("id", 254, "id must be 0..253"),
    ("id", 1.5, "must be an integer"),
    ("min_deg", 200.0, "min_deg .* must be below max_deg"),
    ("max_speed_dps", 0, "max_speed_dps must be in"),
    ("max_speed_dps", 1000, "max_speed_dps must be in"),
    ("offset_deg", "zero", "must be a number"),
])
def test_bad_joint_values(key, value, match):
    d = shipped_data()
    d["joints"]["right_gamma"][key] = value
    _fails(d, match)


def test_missing_joint_key_and_bad_groups_and_bus():
    d = shipped_data()
    del d["joints"]["right_gamma"]["max_speed_dps"]
    _fails(d, "missing max_speed_dps")
    d = shipped_data()
    d["groups"]["right_arm"] = ["right_alpha", "right_wrist"]
    _fails(d, "unknown joint.*right_wrist")
    d = shipped_data()
    d["bus"]["baud"] = 2_000_000
    _fails(d, "baud 2000000 is outside")
    # 2 Mbps / (value + 1): 300000 falls between 333333 (5) and 285714 (6), 4.8 % off
    d["bus"]["baud"] = 300_000
    _fails(d, r"300000 is not a rate the RX-28 can run at .*nearest: 285714 bps, register "
              r"value 6, 4.8 % off")
    d = shipped_data()
    d["bus"]["status_return_level"] = 3
    _fails(d, "status_return_level must be 0, 1 or 2")


# 57600 and 115200 are 0.8 % and 2.1 % off the servo's rates
@pytest.mark.parametrize("ok", [57600, 115200, 200000, 250000, 400000, 500000, 1_000_000, 9600])
def test_bauds_near_a_servo_rate_are_accepted(ok):
    d = shipped_data()
    d["bus"]["baud"] = ok
    assert parse_robot_config(d, "robot.toml").bus.baud == ok


@pytest.mark.parametrize("key,bad,good,match", [
    ("return_delay_us", 509, 508, r"return_delay_us must be 0\.\.508 \(the servo's range\)"),
    ("return_delay_us", -1, 0, "return_delay_us must be 0..508"),
    ("latency_ms", 100.5, 16, "latency_ms must be 0..100"),
    ("timeout_ms", 0.4, 0.5, r"timeout_ms must be 0\.5\.\.1000"),
    ("retries", 11, 10, "retries must be 0..10"),
    ("retries", 1.5, 0, "retries must be an integer"),
    ("latency_ms", "1", 1, "latency_ms must be a number"),
])
def test_bus_numbers_are_range_checked(key, bad, good, match):
    d = shipped_data()
    d["bus"][key] = bad
    _fails(d, match)
    d["bus"][key] = good
    assert getattr(parse_robot_config(d, "robot.toml").bus, key) == good


def test_a_one_arm_config_is_valid():
    d = shipped_data()
    for name in [n for n in d["joints"] if n.startswith("left") or n == "torso"]:
        del d["joints"][name]
    d["groups"] = {"right_arm": list(d["joints"])}
    cfg = parse_robot_config(d, "one_arm.toml")
    assert list(cfg.joints) == ["right_alpha", "right_beta", "right_gamma", "right_theta"]
    assert cfg.joint_for_id(3) == "right_gamma" and cfg.joint_for_id(9) is None


def test_default_config_follows_zeno_assets_and_says_so_when_missing(tmp_path, monkeypatch):
    import shutil

    from zeno_session import paths

    # ZENO_ASSETS pointing at a copy of the assets folder: that file is the one loaded
    assets = tmp_path / "assets"
    assets.mkdir()
    shutil.copy(SHIPPED, assets / "zeno.toml")
    monkeypatch.setenv("ZENO_ASSETS", str(assets))
    assert load_robot_config().source == str(assets / "zeno.toml")
    # ZENO_ASSETS without the file: the error names the path and the variable
    monkeypatch.setenv("ZENO_ASSETS", str(tmp_path / "empty"))
    with pytest.raises(InputError) as e:
        load_robot_config()
    assert e.value.source == str(tmp_path / "empty" / "zeno.toml")
    assert "ZENO_ASSETS=" in e.value.message and "--config" in e.value.message
    # a non-editable install: no assets/ beside the package and no ZENO_ASSETS
    monkeypatch.delenv("ZENO_ASSETS")
    monkeypatch.setattr(paths, "REPO_DIR", tmp_path / "site-packages")
    with pytest.raises(InputError) as e:
        load_robot_config()
    assert "non-editable install" in e.value.message and "set ZENO_ASSETS" in e.value.message
