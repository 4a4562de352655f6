#!/usr/bin/env python3
"""Generate the ROS 2 CDR fixtures that hetbo-link's ros2 tests check against.

The bytes come from independent implementations, never from hetbo:
  * CDR messages: the `rosbags` package's serializer (rosbags.typesys,
    ROS 2 Jazzy type store), including the 4-byte encapsulation header;
  * rmw_zenoh attachments: eclipse-zenoh's `zenoh.ext.z_serialize`, the
    serializer rmw_zenoh's own attachment format is defined by
    (int64 sequence number, int64 source timestamp, 16-byte source GID);
  * RIHS01 type hashes: rosbags' `hash_rihs01` (REP 2011).

Run it in a throwaway venv:
    python3 -m venv /tmp/ros2fx && /tmp/ros2fx/bin/pip install rosbags eclipse-zenoh==1.10.2
    /tmp/ros2fx/bin/python tests/ros2/gen_fixtures.py
It rewrites tests/ros2/fixtures.json (temp file + rename).
"""

import json
import math
import os
import random
import struct

import zenoh.ext as ze
from rosbags.typesys import Stores, get_typestore

HERE = os.path.dirname(os.path.abspath(__file__))
OUT = os.path.join(HERE, "fixtures.json")

ts = get_typestore(Stores.ROS2_JAZZY)
T = ts.types
Time = T["builtin_interfaces/msg/Time"]
Header = T["std_msgs/msg/Header"]
Vector3 = T["geometry_msgs/msg/Vector3"]
Twist = T["geometry_msgs/msg/Twist"]
Point = T["geometry_msgs/msg/Point"]
Quaternion = T["geometry_msgs/msg/Quaternion"]
Pose = T["geometry_msgs/msg/Pose"]
PoseWithCovariance = T["geometry_msgs/msg/PoseWithCovariance"]
TwistWithCovariance = T["geometry_msgs/msg/TwistWithCovariance"]
Odometry = T["nav_msgs/msg/Odometry"]

import numpy as np  # rosbags depends on numpy; covariances are float64 arrays


def twist_case(name, lin, ang, little_endian=True):
    msg = Twist(linear=Vector3(*lin), angular=Vector3(*ang))
    data = ts.serialize_cdr(msg, "geometry_msgs/msg/Twist", little_endian=little_endian)
    back = ts.deserialize_cdr(bytes(data), "geometry_msgs/msg/Twist")
    assert (back.linear.x, back.angular.z) == (lin[0], ang[2])
    return {"name": name, "type": "geometry_msgs/msg/Twist", "little_endian": little_endian,
            "linear": list(lin), "angular": list(ang), "cdr": bytes(data).hex()}


def odom_case(name, rng, frame_id, child, sec, nanosec, little_endian=True):
    pos = [rng.uniform(-5, 5) for _ in range(3)]
    yaw = rng.uniform(-math.pi, math.pi)
    quat = [0.0, 0.0, math.sin(yaw / 2), math.cos(yaw / 2)]
    lin = [rng.uniform(-1, 1) for _ in range(3)]
    ang = [rng.uniform(-2, 2) for _ in range(3)]
    pcov = [rng.uniform(-1, 1) for _ in range(36)]
    tcov = [rng.uniform(-1, 1) for _ in range(36)]
    msg = Odometry(
        header=Header(stamp=Time(sec=sec, nanosec=nanosec), frame_id=frame_id),
        child_frame_id=child,
        pose=PoseWithCovariance(pose=Pose(position=Point(*pos), orientation=Quaternion(*quat)),
                                covariance=np.array(pcov, dtype=np.float64)),
        twist=TwistWithCovariance(twist=Twist(linear=Vector3(*lin), angular=Vector3(*ang)),
                                  covariance=np.array(tcov, dtype=np.float64)),
    )
    data = ts.serialize_cdr(msg, "nav_msgs/msg/Odometry", little_endian=little_endian)
    back = ts.deserialize_cdr(bytes(data), "nav_msgs/msg/Odometry")
    assert back.child_frame_id == child and back.header.stamp.nanosec == nanosec
    # Exact values as the hex of their little-endian float64 bytes, so no
    # reader's decimal parsing can round them differently.
    def bits(xs):
        return [struct.pack("<d", x).hex() for x in xs]

    return {"name": name, "type": "nav_msgs/msg/Odometry", "little_endian": little_endian,
            "sec": sec, "nanosec": nanosec, "frame_id": frame_id, "child_frame_id": child,
            "position": pos, "orientation": quat, "pose_covariance": pcov,
            "linear": lin, "angular": ang, "twist_covariance": tcov,
            "position_bits": bits(pos), "orientation_bits": bits(quat),
            "pose_covariance_bits": bits(pcov), "linear_bits": bits(lin), "angular_bits": bits(ang),
            "twist_covariance_bits": bits(tcov), "cdr": bytes(data).hex()}


def attachment_case(name, seq, stamp, gid):
    data = ze.z_serialize((ze.Int64(seq), ze.Int64(stamp), bytes(gid))).to_bytes()
    return {"name": name, "sequence_number": seq, "source_timestamp": stamp,
            "source_gid": list(gid), "bytes": data.hex()}


def main():
    rng = random.Random(20261213)
    twists = [
        twist_case("zero", (0.0, 0.0, 0.0), (0.0, 0.0, 0.0)),
        twist_case("forward_turn", (0.2, 0.0, 0.0), (0.0, 0.0, 0.2)),
        twist_case("negative_all", (-1.0, -0.5, -0.25), (-0.125, -2.0, -1.5)),
        twist_case("tiny_and_huge", (1e-300, 1e300, -0.0), (3.141592653589793, 2.5e-7, -1e9)),
        twist_case("big_endian", (0.3, 0.1, 0.0), (0.0, 0.0, -0.7), little_endian=False),
    ]
    # Frame ids of every length modulo 8 exercise the alignment padding
    # between the strings and the first float64.
    frames = [("", ""), ("odom", "base_link"), ("o", "b"), ("map", "base_footprint"),
              ("odom_frame", "ch"), ("robot1/odom", "robot1/base_link"), ("abcdef", "abcdefg"),
              ("abcdefgh", "")]
    odoms = []
    for i, (f, c) in enumerate(frames):
        odoms.append(odom_case(f"odom_{i}", rng, f, c, sec=rng.randrange(0, 2**31),
                               nanosec=rng.randrange(0, 10**9)))
    odoms.append(odom_case("odom_big_endian", rng, "odom", "base_link", 12, 345, little_endian=False))
    odoms.append(odom_case("odom_negative_sec", rng, "odom", "base_link", -3, 999_999_999))
    attachments = [
        attachment_case("first", 0, 0, bytes(16)),
        attachment_case("typical", 42, 1_765_600_000_123_456_789, bytes(range(1, 17))),
        attachment_case("negative", -1, -5, bytes([255] * 16)),
    ]
    out = {
        "generator": "tests/ros2/gen_fixtures.py (rosbags serializer, zenoh.ext.z_serialize)",
        "type_hashes": {
            "geometry_msgs/msg/Twist": ts.hash_rihs01("geometry_msgs/msg/Twist"),
            "nav_msgs/msg/Odometry": ts.hash_rihs01("nav_msgs/msg/Odometry"),
        },
        "twist": twists,
        "odometry": odoms,
        "attachment": attachments,
    }
    tmp = OUT + ".tmp"
    with open(tmp, "w") as fh:
        json.dump(out, fh, indent=1)
        fh.write("\n")
        fh.flush()
        os.fsync(fh.fileno())
    os.replace(tmp, OUT)
    print(f"wrote {OUT}: {len(twists)} twists, {len(odoms)} odometries, {len(attachments)} attachments")


if __name__ == "__main__":
    main()
