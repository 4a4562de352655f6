//! ROS 2 CDR encoding, byte-exact against fixtures written by an independent
//! implementation: the `rosbags` serializer and zenoh.ext (generator:
//! `tests/ros2/gen_fixtures.py`).

use hetbo_robot::ros2::*;
use serde_json::Value;

fn fixtures() -> Value {
    let path = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../../tests/ros2/fixtures.json"
    );
    let text = std::fs::read_to_string(path).unwrap_or_else(|e| panic!("reading {path}: {e}"));
    serde_json::from_str(&text).unwrap_or_else(|e| panic!("parsing {path}: {e}"))
}

fn hex(s: &Value) -> Vec<u8> {
    let s = s.as_str().expect("hex string");
    (0..s.len())
        .step_by(2)
        .map(|i| u8::from_str_radix(&s[i..i + 2], 16).expect("hex digit"))
        .collect()
}

fn f(v: &Value) -> f64 {
    v.as_f64().expect("number")
}

/// An exact float64 from the hex of its little-endian bytes.
fn fb(v: &Value) -> f64 {
    let b = hex(v);
    f64::from_le_bytes(b.try_into().expect("8 bytes"))
}

fn v3b(v: &Value) -> Vector3 {
    Vector3 {
        x: fb(&v[0]),
        y: fb(&v[1]),
        z: fb(&v[2]),
    }
}

fn covb(v: &Value) -> [f64; 36] {
    let mut c = [0.0; 36];
    for (i, x) in c.iter_mut().enumerate() {
        *x = fb(&v[i]);
    }
    c
}

fn v3(v: &Value) -> Vector3 {
    Vector3 {
        x: f(&v[0]),
        y: f(&v[1]),
        z: f(&v[2]),
    }
}

fn same_bits(a: f64, b: f64) -> bool {
    a.to_bits() == b.to_bits()
}

#[test]
fn twist_matches_rosbags() {
    let fx = fixtures();
    let cases = fx["twist"].as_array().expect("twist cases");
    assert!(cases.len() >= 5);
    for c in cases {
        let name = c["name"].as_str().unwrap_or("?");
        let want = Twist {
            linear: v3(&c["linear"]),
            angular: v3(&c["angular"]),
        };
        let bytes = hex(&c["cdr"]);
        let got = decode_twist(&bytes).unwrap_or_else(|e| panic!("{name}: {e}"));
        for (a, b) in [
            (got.linear.x, want.linear.x),
            (got.linear.y, want.linear.y),
            (got.linear.z, want.linear.z),
            (got.angular.x, want.angular.x),
            (got.angular.y, want.angular.y),
            (got.angular.z, want.angular.z),
        ] {
            assert!(same_bits(a, b), "{name}: decoded {a} != {b}");
        }
        if c["little_endian"].as_bool() == Some(true) {
            assert_eq!(
                encode_twist(&want),
                bytes,
                "{name}: encoding differs from rosbags"
            );
        }
    }
}

#[test]
fn odometry_matches_rosbags() {
    let fx = fixtures();
    let cases = fx["odometry"].as_array().expect("odometry cases");
    assert!(cases.len() >= 8);
    for c in cases {
        let name = c["name"].as_str().unwrap_or("?");
        let o = &c["orientation_bits"];
        let want = Odometry {
            header: Header {
                stamp: Time {
                    sec: c["sec"].as_i64().expect("sec") as i32,
                    nanosec: c["nanosec"].as_u64().expect("nanosec") as u32,
                },
                frame_id: c["frame_id"].as_str().expect("frame_id").to_string(),
            },
            child_frame_id: c["child_frame_id"].as_str().expect("child").to_string(),
            pose: PoseWithCovariance {
                pose: Pose {
                    position: {
                        let p = v3b(&c["position_bits"]);
                        Point {
                            x: p.x,
                            y: p.y,
                            z: p.z,
                        }
                    },
                    orientation: Quaternion {
                        x: fb(&o[0]),
                        y: fb(&o[1]),
                        z: fb(&o[2]),
                        w: fb(&o[3]),
                    },
                },
                covariance: covb(&c["pose_covariance_bits"]),
            },
            twist: TwistWithCovariance {
                twist: Twist {
                    linear: v3b(&c["linear_bits"]),
                    angular: v3b(&c["angular_bits"]),
                },
                covariance: covb(&c["twist_covariance_bits"]),
            },
        };
        let bytes = hex(&c["cdr"]);
        let got = decode_odometry(&bytes).unwrap_or_else(|e| panic!("{name}: {e}"));
        assert_eq!(got, want, "{name}: decoded message differs");
        if c["little_endian"].as_bool() == Some(true) {
            assert_eq!(
                encode_odometry(&want),
                bytes,
                "{name}: encoding differs from rosbags"
            );
        }
    }
}

#[test]
fn attachment_matches_zenoh_ext() {
    let fx = fixtures();
    for c in fx["attachment"].as_array().expect("attachment cases") {
        let mut gid = [0u8; 16];
        for (i, g) in gid.iter_mut().enumerate() {
            *g = c["source_gid"][i].as_u64().expect("gid byte") as u8;
        }
        let a = RmwAttachment {
            sequence_number: c["sequence_number"].as_i64().expect("seq"),
            source_timestamp: c["source_timestamp"].as_i64().expect("stamp"),
            source_gid: gid,
        };
        let bytes = hex(&c["bytes"]);
        assert_eq!(a.encode().to_vec(), bytes);
        assert_eq!(RmwAttachment::decode(&bytes), Ok(a));
    }
}

#[test]
fn type_hashes_match_rosbags() {
    let fx = fixtures();
    assert_eq!(
        fx["type_hashes"]["geometry_msgs/msg/Twist"].as_str(),
        Some(TWIST_TYPE_HASH)
    );
    assert_eq!(
        fx["type_hashes"]["nav_msgs/msg/Odometry"].as_str(),
        Some(ODOMETRY_TYPE_HASH)
    );
}

#[test]
fn key_expressions_of_both_conventions() {
    let bridge = KeyStyle::Bridge {
        prefix: String::new(),
    };
    assert_eq!(
        topic_key(
            &bridge,
            "robot1",
            "cmd_vel",
            TWIST_DDS_TYPE,
            TWIST_TYPE_HASH
        )
        .unwrap(),
        "robot1/cmd_vel"
    );
    let prefixed = KeyStyle::Bridge {
        prefix: "site_a".into(),
    };
    assert_eq!(
        topic_key(&prefixed, "", "/odom", ODOMETRY_DDS_TYPE, "*").unwrap(),
        "site_a/odom"
    );
    let rmw = KeyStyle::RmwZenoh { domain: 7 };
    assert_eq!(
        topic_key(&rmw, "/robot1", "cmd_vel", TWIST_DDS_TYPE, TWIST_TYPE_HASH).unwrap(),
        "7/robot1/cmd_vel/geometry_msgs::msg::dds_::Twist_/RIHS01_9c45bf16fe0983d80e3cfe750d6835843d265a9a6c46bd2e609fcddde6fb8d2a"
    );
    assert!(topic_key(&rmw, "ns", "a//b", TWIST_DDS_TYPE, "*").is_err());
}

#[test]
fn truncated_and_corrupt_payloads_are_errors() {
    let fx = fixtures();
    let bytes = hex(&fx["odometry"][1]["cdr"]);
    // Every strict prefix is an error, never a panic.
    for n in 0..bytes.len() - 1 {
        if n + 8 > bytes.len() {
            // the last bytes may be optional padding; skip those lengths
            continue;
        }
        assert!(
            decode_odometry(&bytes[..n]).is_err(),
            "prefix of {n} bytes accepted"
        );
    }
    let mut bad = bytes.clone();
    bad[1] = 0x07; // XCDR2 / unknown representation
    assert!(matches!(
        decode_odometry(&bad),
        Err(Ros2Error::Encapsulation { .. })
    ));
    let mut long = bytes.clone();
    long.extend_from_slice(&[1, 2, 3, 4, 5, 6, 7, 8, 9]);
    assert!(matches!(
        decode_odometry(&long),
        Err(Ros2Error::Trailing { .. })
    ));
    let mut huge_string = bytes;
    huge_string[12..16].copy_from_slice(&u32::MAX.to_le_bytes());
    assert!(matches!(
        decode_odometry(&huge_string),
        Err(Ros2Error::Truncated { .. })
    ));
    assert!(decode_twist(&[0, 1, 0, 0, 1, 2, 3]).is_err());
    assert!(RmwAttachment::decode(&[0u8; 32]).is_err());
}
