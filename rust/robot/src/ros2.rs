//! ROS 2 messages over Zenoh: CDR encoding of `geometry_msgs/msg/Twist`
//! (`cmd_vel`) and `nav_msgs/msg/Odometry` (`odom`), the key expressions of
//! the two ROS 2 ↔ Zenoh conventions, and rmw_zenoh's attachment.
//!
//! # CDR
//!
//! A payload is the 4-byte encapsulation header (`00 01 00 00` for
//! little-endian plain CDR, `00 00 00 00` for big-endian) followed by the
//! message body. Primitives are aligned to their own size (8 for `float64`),
//! measured from the start of the body, not of the payload. A string is a
//! `uint32` length counting the terminating NUL, the UTF-8 bytes and the NUL.
//! Fixed arrays (`float64[36]` covariances) have no length prefix. Encoding
//! always writes little-endian; decoding accepts both byte orders. The
//! byte-exact reference is the `rosbags` serializer
//! (`tests/ros2/gen_fixtures.py`).
//!
//! # Key expressions
//!
//! * zenoh-bridge-ros2dds: a ROS topic `/ns/cmd_vel` appears as
//!   `ns/cmd_vel` (the bridge may add its own namespace prefix).
//! * rmw_zenoh: `<domain>/<topic without leading slash>/<DDS type name>/<type hash>`,
//!   e.g. `0/robot/cmd_vel/geometry_msgs::msg::dds_::Twist_/RIHS01_9c45…`.
//!   Each sample carries an attachment: `int64` sequence number, `int64`
//!   source timestamp (ns since the Unix epoch), and the 16-byte source GID,
//!   serialised as zenoh-ext does it (little-endian integers, the GID as a
//!   LEB128 length `0x10` and the bytes): 33 bytes in all.

use thiserror::Error;

/// Errors of ROS 2 message encoding, decoding and naming.
#[derive(Debug, Error, PartialEq, Eq)]
pub enum Ros2Error {
    /// The payload ended before the field was complete.
    #[error("{msg}: payload of {len} bytes ends inside `{field}` (needs {need} bytes at body offset {at})")]
    Truncated {
        /// Message type.
        msg: &'static str,
        /// Field being read.
        field: &'static str,
        /// Body offset of the field.
        at: usize,
        /// Bytes the field needs.
        need: usize,
        /// Payload length.
        len: usize,
    },
    /// The encapsulation header is not plain CDR.
    #[error("{msg}: encapsulation header {header:02x?} is not plain CDR (00 00 or 00 01 followed by two option bytes)")]
    Encapsulation {
        /// Message type.
        msg: &'static str,
        /// The first bytes.
        header: Vec<u8>,
    },
    /// A string field is not NUL-terminated UTF-8.
    #[error("{msg}: string `{field}` is malformed: {reason}")]
    BadString {
        /// Message type.
        msg: &'static str,
        /// Field name.
        field: &'static str,
        /// What is wrong.
        reason: String,
    },
    /// Bytes after the message that are not alignment padding.
    #[error("{msg}: {extra} trailing bytes after the message")]
    Trailing {
        /// Message type.
        msg: &'static str,
        /// Number of extra bytes.
        extra: usize,
    },
    /// An rmw_zenoh attachment that is not 33 bytes of seq, stamp, GID.
    #[error("rmw_zenoh attachment: {0}")]
    Attachment(String),
    /// A topic, namespace or domain that cannot form a key expression.
    #[error("ROS 2 name `{name}`: {reason}")]
    BadName {
        /// The offending name.
        name: String,
        /// What is wrong.
        reason: String,
    },
}

/// Result of this module.
pub type Result<T, E = Ros2Error> = std::result::Result<T, E>;

/// `builtin_interfaces/msg/Time`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct Time {
    /// Seconds.
    pub sec: i32,
    /// Nanoseconds in [0, 1e9).
    pub nanosec: u32,
}

impl Time {
    /// The time `t` seconds after the epoch of its clock (floor to ns).
    pub fn from_secs(t: f64) -> Self {
        let sec = t.floor();
        let mut nanosec = ((t - sec) * 1e9).round() as u32;
        let mut sec = sec as i32;
        if nanosec >= 1_000_000_000 {
            nanosec -= 1_000_000_000;
            sec += 1;
        }
        Self { sec, nanosec }
    }
    /// Seconds as a float.
    pub fn as_secs(&self) -> f64 {
        self.sec as f64 + self.nanosec as f64 * 1e-9
    }
}

/// `std_msgs/msg/Header`.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Header {
    /// Time stamp.
    pub stamp: Time,
    /// Frame of the data.
    pub frame_id: String,
}

/// `geometry_msgs/msg/Vector3`.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Vector3 {
    /// x.
    pub x: f64,
    /// y.
    pub y: f64,
    /// z.
    pub z: f64,
}

/// `geometry_msgs/msg/Twist`: what `cmd_vel` carries.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Twist {
    /// Linear velocity (m/s), body frame; a ground robot uses `x`.
    pub linear: Vector3,
    /// Angular velocity (rad/s); a ground robot uses `z` (yaw rate).
    pub angular: Vector3,
}

impl Twist {
    /// A planar command: forward speed `v` and yaw rate `omega`.
    pub fn planar(v: f64, omega: f64) -> Self {
        Self {
            linear: Vector3 {
                x: v,
                y: 0.0,
                z: 0.0,
            },
            angular: Vector3 {
                x: 0.0,
                y: 0.0,
                z: omega,
            },
        }
    }
    /// The all-zero command that stops a robot.
    pub fn zero() -> Self {
        Self::default()
    }
}

/// `geometry_msgs/msg/Point`.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Point {
    /// x.
    pub x: f64,
    /// y.
    pub y: f64,
    /// z.
    pub z: f64,
}

/// `geometry_msgs/msg/Quaternion`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Quaternion {
    /// x.
    pub x: f64,
    /// y.
    pub y: f64,
    /// z.
    pub z: f64,
    /// w.
    pub w: f64,
}

impl Default for Quaternion {
    fn default() -> Self {
        Self {
            x: 0.0,
            y: 0.0,
            z: 0.0,
            w: 1.0,
        }
    }
}

impl Quaternion {
    /// Rotation by `yaw` about z.
    pub fn from_yaw(yaw: f64) -> Self {
        Self {
            x: 0.0,
            y: 0.0,
            z: (0.5 * yaw).sin(),
            w: (0.5 * yaw).cos(),
        }
    }
    /// Yaw (rotation about z) in (−π, π], ZYX convention.
    pub fn yaw(&self) -> f64 {
        let (x, y, z, w) = (self.x, self.y, self.z, self.w);
        (2.0 * (w * z + x * y)).atan2(1.0 - 2.0 * (y * y + z * z))
    }
}

/// `geometry_msgs/msg/Pose`.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Pose {
    /// Position.
    pub position: Point,
    /// Orientation.
    pub orientation: Quaternion,
}

/// `geometry_msgs/msg/PoseWithCovariance`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PoseWithCovariance {
    /// Pose.
    pub pose: Pose,
    /// Row-major 6×6 covariance (x, y, z, rot x, rot y, rot z).
    pub covariance: [f64; 36],
}

impl Default for PoseWithCovariance {
    fn default() -> Self {
        Self {
            pose: Pose::default(),
            covariance: [0.0; 36],
        }
    }
}

/// `geometry_msgs/msg/TwistWithCovariance`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TwistWithCovariance {
    /// Twist.
    pub twist: Twist,
    /// Row-major 6×6 covariance.
    pub covariance: [f64; 36],
}

impl Default for TwistWithCovariance {
    fn default() -> Self {
        Self {
            twist: Twist::default(),
            covariance: [0.0; 36],
        }
    }
}

/// `nav_msgs/msg/Odometry`: what `odom` carries.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Odometry {
    /// Stamp and the pose's frame (`odom`).
    pub header: Header,
    /// Frame of the twist (`base_link`).
    pub child_frame_id: String,
    /// Pose in `header.frame_id`.
    pub pose: PoseWithCovariance,
    /// Twist in `child_frame_id`.
    pub twist: TwistWithCovariance,
}

impl Odometry {
    /// The planar state `[x, y, yaw, v, ω]` the unicycle model uses: position,
    /// heading from the quaternion, forward speed and yaw rate in the body frame.
    pub fn planar_state(&self) -> [f64; 5] {
        let p = &self.pose.pose;
        [
            p.position.x,
            p.position.y,
            p.orientation.yaw(),
            self.twist.twist.linear.x,
            self.twist.twist.angular.z,
        ]
    }
}

/// The encapsulation header this module writes: little-endian plain CDR.
pub const CDR_LE_HEADER: [u8; 4] = [0x00, 0x01, 0x00, 0x00];

/// A CDR writer (little-endian) that tracks alignment from the body start.
struct Writer {
    buf: Vec<u8>,
}

impl Writer {
    fn new(capacity: usize) -> Self {
        let mut buf = Vec::with_capacity(capacity + 4);
        buf.extend_from_slice(&CDR_LE_HEADER);
        Self { buf }
    }
    fn align(&mut self, n: usize) {
        let pos = self.buf.len() - 4;
        let pad = (n - pos % n) % n;
        self.buf.resize(self.buf.len() + pad, 0);
    }
    fn u32(&mut self, v: u32) {
        self.align(4);
        self.buf.extend_from_slice(&v.to_le_bytes());
    }
    fn i32(&mut self, v: i32) {
        self.align(4);
        self.buf.extend_from_slice(&v.to_le_bytes());
    }
    fn f64(&mut self, v: f64) {
        self.align(8);
        self.buf.extend_from_slice(&v.to_le_bytes());
    }
    fn string(&mut self, s: &str) {
        // Length counts the NUL; a string longer than u32 cannot be a frame id.
        self.u32(s.len() as u32 + 1);
        self.buf.extend_from_slice(s.as_bytes());
        self.buf.push(0);
    }
    fn vec3(&mut self, v: &Vector3) {
        self.f64(v.x);
        self.f64(v.y);
        self.f64(v.z);
    }
    fn twist(&mut self, t: &Twist) {
        self.vec3(&t.linear);
        self.vec3(&t.angular);
    }
}

/// A CDR reader over a payload with its encapsulation header.
struct Reader<'a> {
    msg: &'static str,
    body: &'a [u8],
    pos: usize,
    le: bool,
    len: usize,
}

impl<'a> Reader<'a> {
    fn new(msg: &'static str, payload: &'a [u8]) -> Result<Self> {
        let le = match payload {
            [0x00, 0x01, _, _, ..] => true,
            [0x00, 0x00, _, _, ..] => false,
            _ => {
                return Err(Ros2Error::Encapsulation {
                    msg,
                    header: payload.iter().take(4).copied().collect(),
                })
            }
        };
        Ok(Self {
            msg,
            body: &payload[4..],
            pos: 0,
            le,
            len: payload.len(),
        })
    }
    fn take(&mut self, field: &'static str, align: usize, n: usize) -> Result<&'a [u8]> {
        let start = self.pos + (align - self.pos % align) % align;
        let end = start.checked_add(n).filter(|&e| e <= self.body.len());
        match end {
            Some(end) => {
                self.pos = end;
                Ok(&self.body[start..end])
            }
            None => Err(Ros2Error::Truncated {
                msg: self.msg,
                field,
                at: start,
                need: n,
                len: self.len,
            }),
        }
    }
    fn u32(&mut self, field: &'static str) -> Result<u32> {
        let b: [u8; 4] = self.take(field, 4, 4)?.try_into().unwrap_or([0; 4]);
        Ok(if self.le {
            u32::from_le_bytes(b)
        } else {
            u32::from_be_bytes(b)
        })
    }
    fn i32(&mut self, field: &'static str) -> Result<i32> {
        let b: [u8; 4] = self.take(field, 4, 4)?.try_into().unwrap_or([0; 4]);
        Ok(if self.le {
            i32::from_le_bytes(b)
        } else {
            i32::from_be_bytes(b)
        })
    }
    fn f64(&mut self, field: &'static str) -> Result<f64> {
        let b: [u8; 8] = self.take(field, 8, 8)?.try_into().unwrap_or([0; 8]);
        Ok(if self.le {
            f64::from_le_bytes(b)
        } else {
            f64::from_be_bytes(b)
        })
    }
    fn string(&mut self, field: &'static str) -> Result<String> {
        let n = self.u32(field)? as usize;
        let msg = self.msg;
        if n == 0 {
            return Err(Ros2Error::BadString {
                msg,
                field,
                reason: "length 0 (must count the NUL)".into(),
            });
        }
        let bytes = self.take(field, 1, n)?;
        let (text, nul) = bytes.split_at(n - 1);
        if nul != [0] {
            return Err(Ros2Error::BadString {
                msg,
                field,
                reason: "not NUL-terminated".into(),
            });
        }
        String::from_utf8(text.to_vec()).map_err(|e| Ros2Error::BadString {
            msg,
            field,
            reason: format!("not UTF-8: {e}"),
        })
    }
    fn vec3(&mut self, field: &'static str) -> Result<Vector3> {
        Ok(Vector3 {
            x: self.f64(field)?,
            y: self.f64(field)?,
            z: self.f64(field)?,
        })
    }
    fn twist(&mut self) -> Result<Twist> {
        Ok(Twist {
            linear: self.vec3("linear")?,
            angular: self.vec3("angular")?,
        })
    }
    fn cov(&mut self, field: &'static str) -> Result<[f64; 36]> {
        let mut c = [0.0; 36];
        for v in c.iter_mut() {
            *v = self.f64(field)?;
        }
        Ok(c)
    }
    /// Up to 7 bytes of zero padding may follow (some writers pad to 8).
    fn finish(self) -> Result<()> {
        let rest = &self.body[self.pos..];
        if rest.len() < 8 && rest.iter().all(|&b| b == 0) {
            Ok(())
        } else {
            Err(Ros2Error::Trailing {
                msg: self.msg,
                extra: rest.len(),
            })
        }
    }
}

/// Encodes a `geometry_msgs/msg/Twist` with its encapsulation header (52 bytes).
pub fn encode_twist(t: &Twist) -> Vec<u8> {
    let mut w = Writer::new(48);
    w.twist(t);
    w.buf
}

/// Decodes a `geometry_msgs/msg/Twist` payload.
pub fn decode_twist(payload: &[u8]) -> Result<Twist> {
    let mut r = Reader::new("geometry_msgs/msg/Twist", payload)?;
    let t = r.twist()?;
    r.finish()?;
    Ok(t)
}

/// Encodes a `nav_msgs/msg/Odometry` with its encapsulation header.
pub fn encode_odometry(o: &Odometry) -> Vec<u8> {
    let mut w = Writer::new(720);
    w.i32(o.header.stamp.sec);
    w.u32(o.header.stamp.nanosec);
    w.string(&o.header.frame_id);
    w.string(&o.child_frame_id);
    let p = &o.pose.pose;
    w.f64(p.position.x);
    w.f64(p.position.y);
    w.f64(p.position.z);
    w.f64(p.orientation.x);
    w.f64(p.orientation.y);
    w.f64(p.orientation.z);
    w.f64(p.orientation.w);
    o.pose.covariance.iter().for_each(|&c| w.f64(c));
    w.twist(&o.twist.twist);
    o.twist.covariance.iter().for_each(|&c| w.f64(c));
    w.buf
}

/// Decodes a `nav_msgs/msg/Odometry` payload.
pub fn decode_odometry(payload: &[u8]) -> Result<Odometry> {
    let mut r = Reader::new("nav_msgs/msg/Odometry", payload)?;
    let stamp = Time {
        sec: r.i32("header.stamp.sec")?,
        nanosec: r.u32("header.stamp.nanosec")?,
    };
    let frame_id = r.string("header.frame_id")?;
    let child_frame_id = r.string("child_frame_id")?;
    let position = Point {
        x: r.f64("pose.position")?,
        y: r.f64("pose.position")?,
        z: r.f64("pose.position")?,
    };
    let orientation = Quaternion {
        x: r.f64("pose.orientation")?,
        y: r.f64("pose.orientation")?,
        z: r.f64("pose.orientation")?,
        w: r.f64("pose.orientation")?,
    };
    let pose_cov = r.cov("pose.covariance")?;
    let twist = r.twist()?;
    let twist_cov = r.cov("twist.covariance")?;
    r.finish()?;
    Ok(Odometry {
        header: Header { stamp, frame_id },
        child_frame_id,
        pose: PoseWithCovariance {
            pose: Pose {
                position,
                orientation,
            },
            covariance: pose_cov,
        },
        twist: TwistWithCovariance {
            twist,
            covariance: twist_cov,
        },
    })
}

/// DDS type name of `geometry_msgs/msg/Twist` as rmw_zenoh puts it in keys.
pub const TWIST_DDS_TYPE: &str = "geometry_msgs::msg::dds_::Twist_";
/// DDS type name of `nav_msgs/msg/Odometry` as rmw_zenoh puts it in keys.
pub const ODOMETRY_DDS_TYPE: &str = "nav_msgs::msg::dds_::Odometry_";
/// RIHS01 type hash of `geometry_msgs/msg/Twist` (ROS 2 Jazzy and later).
pub const TWIST_TYPE_HASH: &str =
    "RIHS01_9c45bf16fe0983d80e3cfe750d6835843d265a9a6c46bd2e609fcddde6fb8d2a";
/// RIHS01 type hash of `nav_msgs/msg/Odometry` (ROS 2 Jazzy and later).
pub const ODOMETRY_TYPE_HASH: &str =
    "RIHS01_3cc97dc7fb7502f8714462c526d369e35b603cfc34d946e3f2eda2766dfec6e0";

/// Which ROS 2 ↔ Zenoh convention names the topics.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum KeyStyle {
    /// zenoh-bridge-ros2dds: `<prefix>/<topic>` (prefix may be empty).
    Bridge {
        /// The bridge's `namespace` setting, empty for none.
        prefix: String,
    },
    /// rmw_zenoh: `<domain>/<topic>/<type>/<hash>`, samples carry an attachment.
    RmwZenoh {
        /// `ROS_DOMAIN_ID`.
        domain: u32,
    },
}

fn clean_segment_path(name: &str, what: &str) -> Result<String> {
    let trimmed = name.trim_matches('/');
    let bad = |reason: &str| Ros2Error::BadName {
        name: name.to_string(),
        reason: format!("{what}: {reason}"),
    };
    if trimmed.split('/').any(|s| s.is_empty()) && !trimmed.is_empty() {
        return Err(bad("has an empty segment (`//`)"));
    }
    if let Some(c) = trimmed
        .chars()
        .find(|c| matches!(c, '*' | '$' | '?' | '#' | ' '))
    {
        return Err(bad(&format!(
            "contains `{c}`, which is not allowed in a ROS 2 name"
        )));
    }
    Ok(trimmed.to_string())
}

/// The fully qualified topic without leading slash: `robot1` + `cmd_vel` → `robot1/cmd_vel`.
pub fn qualified_topic(namespace: &str, topic: &str) -> Result<String> {
    let ns = clean_segment_path(namespace, "namespace")?;
    let t = clean_segment_path(topic, "topic")?;
    if t.is_empty() {
        return Err(Ros2Error::BadName {
            name: topic.to_string(),
            reason: "topic is empty".into(),
        });
    }
    Ok(if ns.is_empty() {
        t
    } else {
        format!("{ns}/{t}")
    })
}

/// The Zenoh key expression of a ROS 2 topic under `style`.
///
/// `dds_type` and `type_hash` are only used by rmw_zenoh; a `type_hash` of
/// `*` matches publishers of any hash (useful to subscribe to distributions
/// whose hashes differ, e.g. Humble's `TypeHashNotSupported`).
pub fn topic_key(
    style: &KeyStyle,
    namespace: &str,
    topic: &str,
    dds_type: &str,
    type_hash: &str,
) -> Result<String> {
    let fq = qualified_topic(namespace, topic)?;
    Ok(match style {
        KeyStyle::Bridge { prefix } => {
            let p = clean_segment_path(prefix, "bridge prefix")?;
            if p.is_empty() {
                fq
            } else {
                format!("{p}/{fq}")
            }
        }
        KeyStyle::RmwZenoh { domain } => format!("{domain}/{fq}/{dds_type}/{type_hash}"),
    })
}

/// The rmw_zenoh per-sample attachment.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct RmwAttachment {
    /// Publisher's sequence number, from 1 (rmw_zenoh counts from 1).
    pub sequence_number: i64,
    /// Source timestamp, ns since the Unix epoch.
    pub source_timestamp: i64,
    /// Publisher GID.
    pub source_gid: [u8; 16],
}

/// Length of an encoded [`RmwAttachment`].
pub const ATTACHMENT_LEN: usize = 33;

impl RmwAttachment {
    /// The zenoh-ext encoding: i64 LE, i64 LE, LEB128 length 16, 16 bytes.
    pub fn encode(&self) -> [u8; ATTACHMENT_LEN] {
        let mut out = [0u8; ATTACHMENT_LEN];
        out[..8].copy_from_slice(&self.sequence_number.to_le_bytes());
        out[8..16].copy_from_slice(&self.source_timestamp.to_le_bytes());
        out[16] = 16;
        out[17..].copy_from_slice(&self.source_gid);
        out
    }
    /// Decodes an attachment, rejecting any other length or GID size.
    pub fn decode(b: &[u8]) -> Result<Self> {
        if b.len() != ATTACHMENT_LEN {
            return Err(Ros2Error::Attachment(format!(
                "{} bytes, expected {ATTACHMENT_LEN}",
                b.len()
            )));
        }
        if b[16] != 16 {
            return Err(Ros2Error::Attachment(format!(
                "GID length byte is {}, expected 16",
                b[16]
            )));
        }
        let i64_at = |i: usize| {
            let mut a = [0u8; 8];
            a.copy_from_slice(&b[i..i + 8]);
            i64::from_le_bytes(a)
        };
        let mut gid = [0u8; 16];
        gid.copy_from_slice(&b[17..]);
        Ok(Self {
            sequence_number: i64_at(0),
            source_timestamp: i64_at(8),
            source_gid: gid,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn yaw_round_trip() {
        for k in -30..30 {
            let y = k as f64 * 0.1;
            let back = Quaternion::from_yaw(y).yaw();
            let d = (back - y + std::f64::consts::PI).rem_euclid(2.0 * std::f64::consts::PI)
                - std::f64::consts::PI;
            assert!(d.abs() < 1e-12, "{y} -> {back}");
        }
    }

    #[test]
    fn time_from_secs_carries() {
        assert_eq!(Time::from_secs(1.9999999999), Time { sec: 2, nanosec: 0 });
        assert_eq!(
            Time::from_secs(-0.5),
            Time {
                sec: -1,
                nanosec: 500_000_000
            }
        );
    }

    #[test]
    fn bad_names_are_rejected() {
        assert!(qualified_topic("a//b", "cmd_vel").is_err());
        assert!(qualified_topic("", "cmd_*").is_err());
        assert!(qualified_topic("ns", "").is_err());
        assert_eq!(
            qualified_topic("/r1/", "/cmd_vel").as_deref(),
            Ok("r1/cmd_vel")
        );
    }
}
