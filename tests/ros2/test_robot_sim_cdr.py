"""robot_sim.py's CDR codec, byte-exact against the rosbags fixtures
(tests/ros2/fixtures.json, written by tests/ros2/gen_fixtures.py)."""

import json
import os
import sys

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, os.path.join(HERE, "..", "..", "scripts", "sim"))

import robot_sim  # noqa: E402

with open(os.path.join(HERE, "fixtures.json")) as fh:
    FX = json.load(fh)


def test_twist_encode_decode():
    for c in FX["twist"]:
        data = bytes.fromhex(c["cdr"])
        lin, ang = robot_sim.decode_twist(data)
        assert list(lin) == c["linear"] and list(ang) == c["angular"], c["name"]
        if c["little_endian"]:
            assert robot_sim.encode_twist(c["linear"], c["angular"]) == data, c["name"]


def test_odometry_encode():
    for c in FX["odometry"]:
        if not c["little_endian"]:
            continue
        got = robot_sim.encode_odometry(c["sec"], c["nanosec"], c["frame_id"], c["child_frame_id"],
                                        c["position"], c["orientation"], c["pose_covariance"],
                                        c["linear"], c["angular"], c["twist_covariance"])
        assert got == bytes.fromhex(c["cdr"]), c["name"]


def test_attachment():
    for c in FX["attachment"]:
        data = bytes.fromhex(c["bytes"])
        assert robot_sim.encode_attachment(c["sequence_number"], c["source_timestamp"], bytes(c["source_gid"])) == data
        assert robot_sim.decode_attachment(data) == (c["sequence_number"], c["source_timestamp"], bytes(c["source_gid"]))


def test_bad_twist_rejected():
    import pytest

    for bad in [b"", b"\x00\x01\x00\x00" + b"\x00" * 40, b"\x07\x01\x00\x00" + b"\x00" * 48]:
        with pytest.raises(robot_sim.CdrError):
            robot_sim.decode_twist(bad)


def test_keys():
    assert robot_sim.topic_key("bridge", "/robot1/", "cmd_vel", "", "") == "robot1/cmd_vel"
    assert (robot_sim.topic_key("rmw", "robot1", "odom", robot_sim.ODOMETRY_DDS_TYPE,
                                FX["type_hashes"]["nav_msgs/msg/Odometry"], domain=3)
            == "3/robot1/odom/nav_msgs::msg::dds_::Odometry_/" + FX["type_hashes"]["nav_msgs/msg/Odometry"])
