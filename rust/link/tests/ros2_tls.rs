//! Transport security for robots: TLS with client certificates (mTLS) plus
//! user/password, the recipe of docs/robot.md, with a CA and certificates
//! generated here. The robot listens on a tls/ endpoint; hetbo's session,
//! configured by `[robot.auth]` of a pubsub.toml, publishes cmd_vel to it;
//! a peer with a certificate of another CA, one without a certificate and
//! one with the right certificate but a wrong password cannot.
//!
//! Needs `--features tls` (scripts/test.sh builds with it); without it the
//! test of the clear error runs instead.

use hetbo_link::{LinkConfig, Role};
use hetbo_robot::open_robot_session;

#[cfg(not(feature = "tls"))]
#[test]
fn tls_settings_without_the_feature_are_an_error() {
    let e = LinkConfig::builtin()
        .with_endpoints(Role::Runtime, &[], &["tls/127.0.0.1:7447".into()])
        .expect_err("a tls/ endpoint in a build without TLS");
    assert!(e.to_string().contains("--features tls"), "{e}");
    let text = format!(
        "{}\n[robot.auth]\nroot_ca_certificate = \"ca.pem\"\n",
        std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/../../pubsub.toml")).unwrap()
    );
    let cfg = LinkConfig::from_toml(&text, "pubsub.toml").expect("parses");
    let e = open_robot_session(&cfg, Role::Runtime).expect_err("TLS settings without TLS");
    assert!(e.to_string().contains("--features tls"), "{e}");
}

#[cfg(feature = "tls")]
mod tls {
    use super::*;
    use hetbo_robot::ros2::{decode_twist, encode_twist, Twist};
    use rcgen::{BasicConstraints, CertificateParams, DnType, IsCa, KeyPair, SanType};
    use std::path::Path;
    use std::sync::{Arc, Mutex};
    use std::time::{Duration, Instant};
    use zenoh::Wait;

    struct Ca {
        cert: rcgen::Certificate,
        key: KeyPair,
    }

    fn ca(name: &str) -> Ca {
        let key = KeyPair::generate().expect("key");
        let mut p = CertificateParams::new(Vec::<String>::new()).expect("params");
        p.is_ca = IsCa::Ca(BasicConstraints::Unconstrained);
        p.distinguished_name.push(DnType::CommonName, name);
        let cert = p.self_signed(&key).expect("self-signed CA");
        Ca { cert, key }
    }

    /// A certificate for `127.0.0.1` / `localhost` signed by `ca`, written
    /// as `<name>.pem` and `<name>.key`.
    fn leaf(dir: &Path, name: &str, ca: &Ca) {
        let key = KeyPair::generate().expect("key");
        let mut p = CertificateParams::new(vec!["localhost".to_string()]).expect("params");
        p.subject_alt_names
            .push(SanType::IpAddress(std::net::Ipv4Addr::LOCALHOST.into()));
        p.distinguished_name.push(DnType::CommonName, name);
        let cert = p.signed_by(&key, &ca.cert, &ca.key).expect("signed");
        std::fs::write(dir.join(format!("{name}.pem")), cert.pem()).unwrap();
        std::fs::write(dir.join(format!("{name}.key")), key.serialize_pem()).unwrap();
    }

    /// The robot: listens on `ep` with mTLS (client certificates of `ca`)
    /// and user/password, and records every cmd_vel it receives.
    fn robot(dir: &Path, ep: &str) -> (zenoh::Session, Arc<Mutex<Vec<f64>>>) {
        let mut c = zenoh::Config::default();
        let p = |f: &str| serde_json::to_string(&dir.join(f)).unwrap();
        for (k, v) in [
            ("mode", "\"peer\"".to_string()),
            ("scouting/multicast/enabled", "false".into()),
            ("listen/endpoints", format!("[\"{ep}\"]")),
            ("connect/endpoints", "[]".into()),
            ("transport/link/tls/root_ca_certificate", p("ca.pem")),
            ("transport/link/tls/listen_certificate", p("robot.pem")),
            ("transport/link/tls/listen_private_key", p("robot.key")),
            ("transport/link/tls/connect_certificate", p("robot.pem")),
            ("transport/link/tls/connect_private_key", p("robot.key")),
            ("transport/link/tls/enable_mtls", "true".into()),
            ("transport/auth/usrpwd/dictionary_file", p("users.txt")),
            ("transport/auth/usrpwd/user", "\"robot\"".into()),
            ("transport/auth/usrpwd/password", "\"robot-pw\"".into()),
        ] {
            c.insert_json5(k, &v).unwrap_or_else(|e| panic!("{k}: {e}"));
        }
        let s = zenoh::open(c).wait().expect("robot session");
        let got = Arc::new(Mutex::new(Vec::new()));
        let g = got.clone();
        s.declare_subscriber("robot/cmd_vel")
            .callback(move |sample| {
                if let Ok(t) = decode_twist(&sample.payload().to_bytes()) {
                    g.lock().unwrap().push(t.linear.x);
                }
            })
            .background()
            .wait()
            .expect("subscriber");
        (s, got)
    }

    /// hetbo's side as docs/robot.md writes it: pubsub.toml's runtime
    /// connects to the robot's tls/ endpoint, `[robot.auth]` holds the
    /// user, the password's variable and the certificates.
    fn hetbo_session(dir: &Path, ep: &str, cert: &str, password_var: &str) -> zenoh::Session {
        let base =
            std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/../../pubsub.toml"))
                .unwrap()
                .replace("listen = [\"tcp/127.0.0.1:7447\"]", "listen = []")
                .replace(
                    "# The runtime connects to nobody by default.\nconnect = []",
                    &format!("connect = [\"{ep}\"]"),
                );
        let mut auth = format!(
            "\n[robot]\n[robot.auth]\nuser = \"hetbo\"\npassword_env = \"{password_var}\"\nroot_ca_certificate = {:?}\n",
            dir.join("ca.pem")
        );
        if !cert.is_empty() {
            auth += &format!(
                "certificate = {:?}\nprivate_key = {:?}\n",
                dir.join(format!("{cert}.pem")),
                dir.join(format!("{cert}.key"))
            );
        }
        let cfg = LinkConfig::from_toml(&(base + &auth), "pubsub.toml").expect("pubsub.toml");
        open_robot_session(&cfg, Role::Runtime).expect("hetbo session")
    }

    /// Publishes cmd_vel with `v` every 50 ms for `how_long`.
    fn drive(s: &zenoh::Session, v: f64, how_long: Duration, stop: impl Fn() -> bool) {
        let t0 = Instant::now();
        while t0.elapsed() < how_long && !stop() {
            s.put("robot/cmd_vel", encode_twist(&Twist::planar(v, 0.0)))
                .wait()
                .expect("put");
            std::thread::sleep(Duration::from_millis(50));
        }
    }

    #[test]
    fn only_a_peer_with_the_right_certificate_and_password_publishes_cmd_vel() {
        let d = tempfile::tempdir().unwrap();
        let dir = d.path();
        let (good, rogue) = (ca("hetbo test CA"), ca("rogue CA"));
        std::fs::write(dir.join("ca.pem"), good.cert.pem()).unwrap();
        leaf(dir, "robot", &good);
        leaf(dir, "hetbo", &good);
        leaf(dir, "stranger", &rogue);
        std::fs::write(dir.join("users.txt"), "robot:robot-pw\nhetbo:hetbo-pw\n").unwrap();
        std::env::set_var("HETBO_TLS_TEST_PW", "hetbo-pw");
        std::env::set_var("HETBO_TLS_TEST_BAD_PW", "guess");
        let ep = format!("tls/127.0.0.1:{}", hetbo_testkit::free_port());
        let (_robot, got) = robot(dir, &ep);

        // hetbo, with the CA's certificate and the password: received.
        let h = hetbo_session(dir, &ep, "hetbo", "HETBO_TLS_TEST_PW");
        let seen = |v: f64| got.lock().unwrap().contains(&v);
        drive(&h, 0.25, Duration::from_secs(15), || seen(0.25));
        assert!(
            seen(0.25),
            "the robot never received hetbo's cmd_vel over TLS"
        );

        // Three peers that must not get through, each given the same window
        // in which a fresh session with the right credentials does (checked
        // last), so that a rejection is not just a slow connection.
        let window = Duration::from_secs(6);
        for (who, cert, pw, v) in [
            (
                "a certificate of another CA",
                "stranger",
                "HETBO_TLS_TEST_PW",
                0.5,
            ),
            ("no client certificate", "", "HETBO_TLS_TEST_PW", 0.6),
            (
                "the right certificate, a wrong password",
                "hetbo",
                "HETBO_TLS_TEST_BAD_PW",
                0.7,
            ),
        ] {
            let s = hetbo_session(dir, &ep, cert, pw);
            drive(&s, v, window, || false);
            assert!(!seen(v), "a peer with {who} published cmd_vel to the robot");
            drop(s);
        }
        // A new session with the right certificate and password gets
        // through within that window, beside the first one still open.
        let fresh = hetbo_session(dir, &ep, "hetbo", "HETBO_TLS_TEST_PW");
        drive(&fresh, 0.3, window, || seen(0.3));
        assert!(
            seen(0.3),
            "a fresh session with the right credentials did not get through within {window:?}: the rejections above prove nothing"
        );
        drop(h);
    }
}
