//! Access control: a robot session that requires Zenoh user/password
//! authentication (`robot_sim.py --usrpwd-dict`) receives no cmd_vel from a
//! peer without credentials, and does from a peer configured through
//! `[robot.auth]` (`AuthConfig::apply`).

use hetbo_robot::ros2::{encode_twist, Twist};
use hetbo_robot::AuthConfig;
use hetbo_testkit::robot::RobotSim;
use std::time::Duration;
use zenoh::Wait;

fn publish_some(session: &zenoh::Session, n: usize) {
    for _ in 0..n {
        // A put without a route simply goes nowhere; errors would be local.
        let _ = session
            .put("robot/cmd_vel", encode_twist(&Twist::planar(0.5, 0.5)))
            .wait();
        std::thread::sleep(Duration::from_millis(20));
    }
}

fn open_with(endpoint: &str, conf: impl FnOnce(&mut zenoh::Config)) -> Option<zenoh::Session> {
    let mut c = zenoh::Config::default();
    c.insert_json5("mode", "\"peer\"").expect("mode");
    c.insert_json5("scouting/multicast/enabled", "false")
        .expect("scouting");
    c.insert_json5("connect/endpoints", &format!("[\"{endpoint}\"]"))
        .expect("connect");
    c.insert_json5("listen/endpoints", "[]").expect("listen");
    conf(&mut c);
    zenoh::open(c).wait().ok()
}

#[test]
fn unauthenticated_peer_cannot_command_the_robot() {
    let dir = std::env::temp_dir().join(format!("hetbo-auth-{}", std::process::id()));
    std::fs::create_dir_all(&dir).expect("temp dir");
    let dict = dir.join("robot_users.txt");
    std::fs::write(&dict, "robot:robot-secret\nhetbo:s3cret-pw\n").expect("write dictionary");
    let mut sim = RobotSim::start(&[
        "--clock",
        "lockstep",
        "--usrpwd-dict",
        dict.to_str().expect("utf-8 path"),
    ]);
    let ep = sim.endpoint();

    // 1. No credentials: the session may open (peer mode retries in the
    //    background) but the robot refuses the transport; nothing arrives.
    if let Some(s) = open_with(&ep, |_| {}) {
        std::thread::sleep(Duration::from_millis(300));
        publish_some(&s, 25);
        drop(s);
    }
    // 2. Wrong password.
    if let Some(s) = open_with(&ep, |c| {
        c.insert_json5("transport/auth/usrpwd/user", "\"hetbo\"")
            .expect("user");
        c.insert_json5("transport/auth/usrpwd/password", "\"guess\"")
            .expect("password");
    }) {
        std::thread::sleep(Duration::from_millis(300));
        publish_some(&s, 25);
        drop(s);
    }
    sim.drain(Duration::from_millis(500));
    assert_eq!(
        sim.count("cmd"),
        0,
        "an unauthenticated peer reached the robot: {:?}",
        sim.log
    );

    // 3. Credentials through [robot.auth]: commands arrive (positive control,
    //    so the test cannot pass just because nothing works).
    std::env::set_var("HETBO_TEST_ROBOT_PASSWORD", "s3cret-pw");
    let auth = AuthConfig {
        user: Some("hetbo".into()),
        password_env: Some("HETBO_TEST_ROBOT_PASSWORD".into()),
        ..AuthConfig::default()
    };
    let s = open_with(&ep, |c| auth.apply(c).expect("apply auth"))
        .expect("authenticated session opens");
    std::thread::sleep(Duration::from_millis(500));
    publish_some(&s, 25);
    let got = sim.wait_event("cmd", Duration::from_secs(5));
    assert!(
        got.is_some(),
        "the authenticated peer's cmd_vel did not arrive: {:?}",
        sim.log
    );
    let _ = std::fs::remove_dir_all(&dir);
}
