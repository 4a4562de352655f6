//! The runtime side: sessions, discovery, lockstep plants, remote rollout models.

use crate::config::{InstanceKeys, LinkConfig, Purpose, Role};
use crate::error::{LinkError, Result};
use crate::wire::{self, Description, Options, RejectStats, Reply, Request, ResetReply, StepReply};
use hetbo_mppi::{BoxError, Dynamics};
use std::fmt;
use std::sync::Arc;
use std::time::{Duration, Instant};
use zenoh::key_expr::KeyExpr;
use zenoh::query::{ConsolidationMode, QueryTarget};
use zenoh::{Session, Wait};

/// Extra wait past a query's own timeout before giving up on the reply
/// channel: Zenoh closes it at the timeout, this is only a backstop.
const BACKSTOP: Duration = Duration::from_millis(250);

static SESSIONS_OPENED: std::sync::atomic::AtomicUsize = std::sync::atomic::AtomicUsize::new(0);

/// How many Zenoh sessions this process has asked Zenoh to open (through
/// [`open_session_for`], whatever the purpose): a run that needs no network
/// (built-in plant and model) opens none.
pub fn sessions_opened() -> usize {
    SESSIONS_OPENED.load(std::sync::atomic::Ordering::Relaxed)
}

/// Opens the one Zenoh session of a process for lockstep plants, with the
/// endpoints of `role`: [`open_session_for`] with [`Purpose::Lockstep`].
pub fn open_session(cfg: &LinkConfig, role: Role) -> Result<Session> {
    open_session_for(cfg, role, Purpose::Lockstep)
}

/// Opens a Zenoh session with the endpoints of `role`, for `purpose`: the
/// one place hetbo opens a session ([`LinkConfig::zenoh_config_for`] says
/// which settings each purpose takes).
///
/// For lockstep plants with `session.cpu_dma_latency_us` set, first holds
/// that CPU wake-up latency request until the process exits, or fails
/// saying why it cannot.
pub fn open_session_for(cfg: &LinkConfig, role: Role, purpose: Purpose) -> Result<Session> {
    if let (Purpose::Lockstep, Some(us)) = (purpose, cfg.session.cpu_dma_latency_us) {
        crate::latency::hold_for_process(us)?;
    }
    let zc = cfg.zenoh_config_for(role, purpose)?;
    let (listen, connect) = match role {
        Role::Runtime => (&cfg.session.runtime.listen, &cfg.session.runtime.connect),
        Role::Simulator => (
            &cfg.session.simulator.listen,
            &cfg.session.simulator.connect,
        ),
    };
    let what = match purpose {
        Purpose::Lockstep => "open session",
        Purpose::Robot => "opening the robot session",
    };
    SESSIONS_OPENED.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
    zenoh::open(zc).wait().map_err(|e| {
        LinkError::zenoh(
            format!("{what} (listen {listen:?}, connect {connect:?})"),
            e,
        )
    })
}

/// One simulator instance: plant name and instance id.
#[derive(Debug, Clone, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub struct SimAddress {
    /// Plant or model name (`pendulum`).
    pub name: String,
    /// Instance id.
    pub instance: String,
}

impl fmt::Display for SimAddress {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}/{}", self.name, self.instance)
    }
}

/// Simulators announced now: all instances of `name`, or every simulator.
///
/// Waits at most `timeout` for liveliness replies; sorted by name, instance.
pub fn discover(
    session: &Session,
    cfg: &LinkConfig,
    name: Option<&str>,
    timeout: Duration,
) -> Result<Vec<SimAddress>> {
    let ke = cfg.liveliness_pattern(name)?;
    let rx = session
        .liveliness()
        .get(&ke)
        .timeout(timeout)
        .wait()
        .map_err(|e| LinkError::zenoh(format!("liveliness query on {ke}"), e))?;
    let deadline = Instant::now() + timeout + BACKSTOP;
    let mut out = Vec::new();
    // The channel closes when the query is complete (or at its timeout).
    while let Ok(Some(reply)) = rx.recv_deadline(deadline) {
        if let Ok(sample) = reply.result() {
            if let Some((n, i)) = cfg.parse_liveliness(sample.key_expr().as_str()) {
                out.push(SimAddress {
                    name: n,
                    instance: i,
                });
            }
        }
    }
    out.sort();
    out.dedup();
    Ok(out)
}

/// Waits until an instance of `name` (the given `instance`, or any) is
/// announced, up to `timeout`; with several, the first in sort order.
///
/// This is how a runtime started after its simulator binds to it: the
/// simulator's connection retry brings it in within `connect_retry_max_ms`.
pub fn wait_for(
    session: &Session,
    cfg: &LinkConfig,
    name: &str,
    instance: Option<&str>,
    timeout: Duration,
) -> Result<SimAddress> {
    let deadline = Instant::now() + timeout;
    loop {
        let now = Instant::now();
        let slice = deadline
            .saturating_duration_since(now)
            .min(Duration::from_millis(300))
            .max(Duration::from_millis(1));
        let found = discover(session, cfg, Some(name), slice)?;
        if let Some(a) = found
            .into_iter()
            .find(|a| instance.is_none_or(|i| a.instance == i))
        {
            return Ok(a);
        }
        if Instant::now() >= deadline {
            let what = match instance {
                Some(i) => format!("{name}/{i}"),
                None => name.to_string(),
            };
            return Err(LinkError::NotFound {
                what,
                key: cfg.liveliness_pattern(Some(name))?.to_string(),
                timeout,
            });
        }
        std::thread::sleep(Duration::from_millis(20));
    }
}

/// What Zenoh itself answers a query with when its timeout elapses.
const ZENOH_TIMEOUT_REPLY: &[u8] = b"Timeout";

/// A Zenoh error reply whose payload is not a protocol frame: Zenoh's own
/// (its timeout, or a routing failure), not a simulator's. A timeout is
/// reported as the timeout it is.
fn zenoh_error_reply(
    key: &KeyExpr<'_>,
    payload: &[u8],
    timeout: Duration,
    t0: Instant,
) -> LinkError {
    if payload == ZENOH_TIMEOUT_REPLY || t0.elapsed() >= timeout {
        return LinkError::NoAnswer {
            key: key.to_string(),
            timeout,
        };
    }
    LinkError::Zenoh {
        what: format!("query on {key}"),
        message: format!(
            "error reply without a protocol frame: {:?}",
            String::from_utf8_lossy(payload)
        ),
    }
}

/// One query, one reply: sends `payload` to `key` and decodes the answer.
/// An `error` reply becomes [`LinkError::Remote`]; no reply within `timeout`
/// becomes [`LinkError::NoAnswer`] — never a hang.
pub(crate) fn query(
    session: &Session,
    key: &KeyExpr<'static>,
    payload: Vec<u8>,
    timeout: Duration,
    stats: &RejectStats,
) -> Result<Reply> {
    let t0 = Instant::now();
    let rx = session
        .get(key)
        .payload(payload)
        .target(QueryTarget::BestMatching)
        // No consolidation: deliver the reply as soon as it arrives.
        .consolidation(ConsolidationMode::None)
        .timeout(timeout)
        .wait()
        .map_err(|e| LinkError::zenoh(format!("query on {key}"), e))?;
    let reply = match rx.recv_deadline(Instant::now() + timeout + BACKSTOP) {
        Ok(Some(r)) => r,
        _ => {
            return Err(LinkError::NoAnswer {
                key: key.to_string(),
                timeout,
            })
        }
    };
    let bytes = match reply.result() {
        Ok(sample) => sample.payload().to_bytes(),
        // A simulator may send its `error` frame as a Zenoh error reply.
        Err(err) => {
            let b = err.payload().to_bytes();
            if !b.starts_with(&wire::MAGIC) {
                return Err(zenoh_error_reply(key, &b, timeout, t0));
            }
            b
        }
    };
    match wire::decode_reply_counted(&bytes, stats) {
        Ok(Reply::Error(e)) => Err(LinkError::Remote {
            key: key.to_string(),
            code: e.code.to_string(),
            message: e.message,
        }),
        Ok(r) => Ok(r),
        Err(source) => Err(LinkError::BadReply {
            key: key.to_string(),
            source,
        }),
    }
}

fn unexpected(key: &KeyExpr<'_>, want: &str, got: &Reply) -> LinkError {
    LinkError::Protocol {
        key: key.to_string(),
        message: format!("asked for {want}, got a {} reply", got.op()),
    }
}

fn check_len(key: &KeyExpr<'_>, what: &str, got: usize, want: usize) -> Result<()> {
    if got != want {
        return Err(LinkError::Protocol {
            key: key.to_string(),
            message: format!("{what} has {got} values, describe said {want}"),
        });
    }
    Ok(())
}

/// A lockstep plant: one simulator instance reached by queries.
///
/// `Send + Sync`; every call blocks (zenoh's `Wait`) for at most its timeout
/// from `pubsub.toml`. Clone it freely: clones share the session.
#[derive(Clone)]
pub struct PlantClient {
    session: Session,
    addr: SimAddress,
    keys: InstanceKeys,
    desc: Description,
    reset_t: Duration,
    step_t: Duration,
    rollout_t: Duration,
    stats: Arc<RejectStats>,
    options: Options,
}

impl fmt::Debug for PlantClient {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.debug_struct("PlantClient")
            .field("addr", &self.addr)
            .field("desc", &self.desc)
            .finish()
    }
}

impl PlantClient {
    /// Binds to one instance: asks for its description and checks it.
    pub fn connect(session: &Session, cfg: &LinkConfig, addr: &SimAddress) -> Result<Self> {
        Self::connect_with(session, cfg, addr, Options::new())
    }

    /// [`PlantClient::connect`] with the experiment's `options`, sent in
    /// the describe request and in every reset (docs/protocol.md): a
    /// simulator refuses options it does not take when it is bound.
    pub fn connect_with(
        session: &Session,
        cfg: &LinkConfig,
        addr: &SimAddress,
        options: Options,
    ) -> Result<Self> {
        let keys = cfg.instance_keys(&addr.name, &addr.instance)?;
        let stats = Arc::new(RejectStats::default());
        let r = query(
            session,
            &keys.describe,
            Request::Describe {
                options: options.clone(),
            }
            .encode(),
            cfg.timeouts.describe(),
            &stats,
        )?;
        let desc = match r {
            Reply::Describe(d) => d,
            other => return Err(unexpected(&keys.describe, "describe", &other)),
        };
        if desc.name != addr.name || desc.instance != addr.instance {
            return Err(LinkError::Protocol {
                key: keys.describe.to_string(),
                message: format!(
                    "simulator calls itself {}/{}, expected {addr}",
                    desc.name, desc.instance
                ),
            });
        }
        Ok(Self {
            session: session.clone(),
            addr: addr.clone(),
            keys,
            desc,
            reset_t: cfg.timeouts.reset(),
            step_t: cfg.timeouts.step(),
            rollout_t: cfg.timeouts.rollout(),
            stats,
            options,
        })
    }

    /// Waits (up to `timeout_ms` of discovery) for an instance of `name` and binds to it.
    pub fn connect_by_name(
        session: &Session,
        cfg: &LinkConfig,
        name: &str,
        instance: Option<&str>,
    ) -> Result<Self> {
        let a = wait_for(session, cfg, name, instance, cfg.timeouts.discovery())?;
        Self::connect(session, cfg, &a)
    }

    /// The instance this client is bound to.
    pub fn address(&self) -> &SimAddress {
        &self.addr
    }

    /// What the simulator said about itself.
    pub fn description(&self) -> &Description {
        &self.desc
    }

    /// Malformed replies seen by this client (and its clones).
    pub fn rejects(&self) -> &RejectStats {
        &self.stats
    }

    /// Starts an episode: `Some(seed)` randomises the initial state, `None` is nominal.
    pub fn reset(&self, seed: Option<u64>) -> Result<ResetReply> {
        let k = &self.keys.reset;
        match query(
            &self.session,
            k,
            Request::Reset {
                seed,
                options: self.options.clone(),
            }
            .encode(),
            self.reset_t,
            &self.stats,
        )? {
            Reply::Reset(r) => {
                check_len(k, "reset obs", r.obs.len(), self.desc.obs_dim)?;
                check_len(k, "reset state", r.state.len(), self.desc.state_dim)?;
                Ok(r)
            }
            other => Err(unexpected(k, "reset", &other)),
        }
    }

    /// Applies one action and returns what the plant did.
    pub fn step(&self, action: &[f64]) -> Result<StepReply> {
        if action.len() != self.desc.action_dim {
            return Err(LinkError::Dim {
                what: "step action",
                expected: self.desc.action_dim,
                got: action.len(),
            });
        }
        let k = &self.keys.step;
        match query(
            &self.session,
            k,
            wire::encode_step_request(action),
            self.step_t,
            &self.stats,
        )? {
            Reply::Step(r) => {
                check_len(k, "step obs", r.obs.len(), self.desc.obs_dim)?;
                check_len(k, "step state", r.state.len(), self.desc.state_dim)?;
                if r.reward.is_some() != self.desc.reward {
                    return Err(LinkError::Protocol {
                        key: k.to_string(),
                        message: format!(
                            "step reward is {:?} but describe.reward = {}",
                            r.reward, self.desc.reward
                        ),
                    });
                }
                Ok(r)
            }
            other => Err(unexpected(k, "step", &other)),
        }
    }

    /// Rolls out `m` sequences of `horizon` controls from `state`; `out` gets
    /// `m × horizon × obs_dim` observations.
    pub fn rollout(
        &self,
        state: &[f64],
        controls: &[f64],
        m: usize,
        horizon: usize,
        out: &mut [f64],
    ) -> Result<()> {
        rollout_query(
            &self.session,
            &self.keys.rollout,
            &self.desc,
            self.rollout_t,
            &self.stats,
            (state, controls, m, horizon),
            out,
        )
    }

    /// The simulator's physics as an MPPI rollout model (one query per MPPI step).
    pub fn remote_model(&self) -> Result<RemoteModel> {
        if !self.desc.rollout {
            return Err(LinkError::NoRollout(self.addr.to_string()));
        }
        Ok(RemoteModel {
            session: self.session.clone(),
            key: self.keys.rollout.clone(),
            desc: self.desc.clone(),
            timeout: self.rollout_t,
            stats: self.stats.clone(),
        })
    }
}

type RolloutArgs<'a> = (&'a [f64], &'a [f64], usize, usize);

fn rollout_query(
    session: &Session,
    k: &KeyExpr<'static>,
    d: &Description,
    timeout: Duration,
    stats: &RejectStats,
    (state, controls, m, horizon): RolloutArgs<'_>,
    out: &mut [f64],
) -> Result<()> {
    // Saturating: a product too large for memory is a mismatch, not an overflow.
    let len = |per: usize| m.saturating_mul(horizon).saturating_mul(per);
    let checks = [
        ("rollout start state", d.state_dim, state.len()),
        ("rollout controls", len(d.action_dim), controls.len()),
        ("rollout output", len(d.obs_dim), out.len()),
    ];
    for (what, expected, got) in checks {
        if expected != got {
            return Err(LinkError::Dim {
                what,
                expected,
                got,
            });
        }
    }
    let req = wire::encode_rollout_request(state, controls, m, horizon, d.action_dim);
    match query(session, k, req, timeout, stats)? {
        Reply::Rollout(r) => {
            if (r.m, r.horizon, r.obs_dim) != (m, horizon, d.obs_dim) {
                return Err(LinkError::Protocol {
                    key: k.to_string(),
                    message: format!(
                        "rollout obs has shape [{}, {}, {}], expected [{m}, {horizon}, {}]",
                        r.m, r.horizon, r.obs_dim, d.obs_dim
                    ),
                });
            }
            out.copy_from_slice(&r.obs);
            Ok(())
        }
        other => Err(unexpected(k, "rollout", &other)),
    }
}

/// MPPI's rollout model on a remote simulator's physics.
///
/// Implements [`hetbo_mppi::Dynamics`]: each [`Dynamics::rollout`] call is one
/// rollout query carrying all M × T controls. `Send + Sync`.
#[derive(Clone)]
pub struct RemoteModel {
    session: Session,
    key: KeyExpr<'static>,
    desc: Description,
    timeout: Duration,
    stats: Arc<RejectStats>,
}

impl fmt::Debug for RemoteModel {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.debug_struct("RemoteModel")
            .field("key", &self.key.as_str())
            .finish()
    }
}

impl RemoteModel {
    /// The description of the simulator behind it.
    pub fn description(&self) -> &Description {
        &self.desc
    }

    /// [`Dynamics::rollout`] with the link's own error, for a caller that
    /// tells a simulator that stopped answering from a refused request.
    pub fn query_rollout(
        &self,
        state: &[f64],
        controls: &[f64],
        m: usize,
        horizon: usize,
        out: &mut [f64],
    ) -> Result<()> {
        rollout_query(
            &self.session,
            &self.key,
            &self.desc,
            self.timeout,
            &self.stats,
            (state, controls, m, horizon),
            out,
        )
    }
}

impl Dynamics for RemoteModel {
    fn state_dim(&self) -> usize {
        self.desc.state_dim
    }
    fn obs_dim(&self) -> usize {
        self.desc.obs_dim
    }
    fn action_dim(&self) -> usize {
        self.desc.action_dim
    }
    fn dt(&self) -> f64 {
        self.desc.dt
    }
    fn rollout(
        &self,
        state: &[f64],
        controls: &[f64],
        m: usize,
        horizon: usize,
        out: &mut [f64],
    ) -> Result<(), BoxError> {
        self.query_rollout(state, controls, m, horizon, out)
            .map_err(|e| Box::new(e) as BoxError)
    }
}

/// One line of `hetbo ls`: an announced simulator and, if it answered, its description.
#[derive(Debug)]
pub struct Listing {
    /// The instance.
    pub address: SimAddress,
    /// Its description, or why it could not be had.
    pub description: Result<Description>,
}

/// Discovers simulators and asks each for its description.
pub fn list(
    session: &Session,
    cfg: &LinkConfig,
    name: Option<&str>,
    timeout: Duration,
) -> Result<Vec<Listing>> {
    let found = discover(session, cfg, name, timeout)?;
    let stats = RejectStats::default();
    let mut out = Vec::with_capacity(found.len());
    for a in found {
        let keys = cfg.instance_keys(&a.name, &a.instance)?;
        let d = match query(
            session,
            &keys.describe,
            Request::Describe {
                options: Options::new(),
            }
            .encode(),
            cfg.timeouts.describe(),
            &stats,
        ) {
            Ok(Reply::Describe(d)) => Ok(d),
            Ok(other) => Err(unexpected(&keys.describe, "describe", &other)),
            Err(e) => Err(e),
        };
        out.push(Listing {
            address: a,
            description: d,
        });
    }
    Ok(out)
}
