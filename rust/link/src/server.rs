//! The simulator side: serves a [`hetbo_mppi::Model`] as plant and rollout model.

use crate::client::SimAddress;
use crate::config::{check_chunk, LinkConfig};
use crate::error::{LinkError, Result};
use crate::wire::{
    self, Description, ErrorCode, ErrorReply, Kind, RejectStats, Reply, Request, ResetReply,
    RolloutReply, RolloutRequest, StepReply,
};
use hetbo_mppi::{Dynamics, Model, ModelDynamics, SimStepError, Simulator};
use std::panic::{catch_unwind, AssertUnwindSafe};
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{Arc, Mutex};
use zenoh::liveliness::LivelinessToken;
use zenoh::query::{Query, Queryable};
use zenoh::{Session, Wait};

/// Largest rollout output accepted, in f64 (bounds memory a peer can make us allocate).
pub const MAX_ROLLOUT_VALUES: usize = 1 << 26;

/// How a simulator serves its model.
#[derive(Debug, Clone, Default)]
pub struct SimOptions {
    /// Instance id; `None` draws 8 random hex digits.
    pub instance: Option<String>,
    /// Process-noise standard deviation added to the state after each step:
    /// empty for none, one value for every entry, or one per state entry.
    pub noise: Vec<f64>,
    /// Seed of the simulator, mixed with each episode's reset seed.
    pub seed: u64,
    /// Do not randomise the initial state on `reset{seed}` (it is always
    /// randomised by `Model::init_spread` otherwise; `reset{null}` never is).
    pub no_init_randomisation: bool,
}

/// Request and rejection counts of a running simulator.
#[derive(Debug, Default)]
pub struct ServerStats {
    requests: AtomicU64,
    errors: AtomicU64,
    /// Frames rejected by the decoder, by code.
    pub rejects: RejectStats,
}

impl ServerStats {
    /// Requests received (well-formed or not).
    pub fn requests(&self) -> u64 {
        self.requests.load(Ordering::Relaxed)
    }
    /// Requests answered with an `error` reply.
    pub fn errors(&self) -> u64 {
        self.errors.load(Ordering::Relaxed)
    }
}

struct Core<M: Model> {
    model: M,
    dynamics: ModelDynamics<M>,
    desc: Description,
    sim: Mutex<Simulator<M>>,
    stats: Arc<ServerStats>,
}

fn err(code: ErrorCode, message: impl Into<String>) -> Reply {
    Reply::Error(ErrorReply {
        code,
        message: message.into(),
    })
}

/// The queryable a request arrived on.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Channel {
    /// `describe`.
    Describe,
    /// `reset`.
    Reset,
    /// `step`.
    Step,
    /// `rollout`.
    Rollout,
}

impl Channel {
    /// The channel's name, as in `pubsub.toml`'s `[keys]` and a request's `op`.
    pub fn as_str(self) -> &'static str {
        match self {
            Self::Describe => "describe",
            Self::Reset => "reset",
            Self::Step => "step",
            Self::Rollout => "rollout",
        }
    }
}

fn panic_text(p: &(dyn std::any::Any + Send)) -> &str {
    p.downcast_ref::<&str>()
        .copied()
        .or_else(|| p.downcast_ref::<String>().map(String::as_str))
        .unwrap_or("no message")
}

impl<M: Model> Core<M> {
    fn handle(&self, channel: Channel, bytes: &[u8]) -> Reply {
        let req = match wire::decode_request_counted(bytes, &self.stats.rejects) {
            Ok(r) => r,
            Err(e) => return Reply::from_wire_error(&e),
        };
        if req.op() != channel.as_str() {
            return err(
                ErrorCode::BadRequest,
                format!(
                    "the {} queryable got a {} request",
                    channel.as_str(),
                    req.op()
                ),
            );
        }
        match req {
            Request::Describe { options } | Request::Reset { options, .. }
                if !options.is_empty() =>
            {
                let names: Vec<&str> = options.keys().map(String::as_str).collect();
                err(
                    ErrorCode::BadRequest,
                    format!(
                        "{}: hetbo sim serves the built-in model `{}`, which takes no options (got options {}); remove `options` from the experiment's zenoh{{…}}",
                        channel.as_str(),
                        self.desc.name,
                        names.join(", ")
                    ),
                )
            }
            Request::Describe { .. } => Reply::Describe(self.desc.clone()),
            Request::Reset { seed, .. } => self.reset(seed),
            Request::Step { action } => self.step(&action),
            Request::Rollout(r) => self.rollout(r),
        }
    }

    fn lock(&self) -> std::sync::MutexGuard<'_, Simulator<M>> {
        // A panic while holding the lock cannot leave the episode half
        // written in a way that matters: reset overwrites it whole.
        self.sim.lock().unwrap_or_else(|p| p.into_inner())
    }

    fn reset(&self, seed: Option<u64>) -> Reply {
        let s = self.lock().reset(seed);
        Reply::Reset(ResetReply {
            obs: s.clone(),
            state: s,
            t: 0.0,
        })
    }

    fn step(&self, action: &[f64]) -> Reply {
        let mut sim = self.lock();
        match sim.step(action) {
            Ok((next, t)) => Reply::Step(StepReply {
                obs: next.to_vec(),
                state: next.to_vec(),
                t,
                reward: None,
                terminated: false,
                truncated: false,
            }),
            Err(e) => {
                let code = match e {
                    SimStepError::ActionDim { .. } => ErrorCode::BadRequest,
                    SimStepError::NotReset => ErrorCode::NotReset,
                    SimStepError::NonFinite { .. } => ErrorCode::Internal,
                };
                err(code, e.to_string())
            }
        }
    }

    fn rollout(&self, r: RolloutRequest) -> Reply {
        let (nx, nu) = (self.model.state_dim(), self.model.action_dim());
        if r.state.len() != nx {
            return err(
                ErrorCode::BadRequest,
                format!(
                    "rollout: state has shape [{}], expected [{nx}]",
                    r.state.len()
                ),
            );
        }
        if r.action_dim != nu {
            return err(
                ErrorCode::BadRequest,
                format!(
                    "rollout: controls have shape [{}, {}, {}], expected [M, T, {nu}]",
                    r.m, r.horizon, r.action_dim
                ),
            );
        }
        if r.m == 0 || r.horizon == 0 {
            return err(
                ErrorCode::BadRequest,
                format!(
                    "rollout: controls have shape [{}, {}, {}]: M (rollouts) and T (horizon) must be ≥ 1",
                    r.m, r.horizon, r.action_dim
                ),
            );
        }
        let n = r.m.checked_mul(r.horizon).and_then(|k| k.checked_mul(nx));
        let Some(n) = n.filter(|n| *n <= MAX_ROLLOUT_VALUES) else {
            return err(
                ErrorCode::BadRequest,
                format!(
                    "rollout: controls have shape [{}, {}, {}]: M × T × state_dim ({} × {} × {nx}) exceeds {MAX_ROLLOUT_VALUES} values",
                    r.m, r.horizon, r.action_dim, r.m, r.horizon
                ),
            );
        };
        let mut obs = vec![0.0; n];
        if let Err(e) = self
            .dynamics
            .rollout(&r.state, &r.controls, r.m, r.horizon, &mut obs)
        {
            return err(ErrorCode::Internal, format!("rollout: {e}"));
        }
        Reply::Rollout(RolloutReply {
            obs,
            m: r.m,
            horizon: r.horizon,
            obs_dim: nx,
        })
    }
}

/// What a simulator answers, without the network: decodes a request frame
/// that arrived on one channel and encodes the reply frame. [`SimServer`]
/// serves one on Zenoh; it is public so that the request handling can be
/// exercised (and fuzzed) in-process.
///
/// No input makes it panic or stop answering: frames are validated before
/// anything is computed from them, and a panic inside the model (a bug) is
/// caught and answered with an `internal` error, after which it keeps serving.
pub struct SimService<M: Model> {
    core: Core<M>,
}

impl<M: Model> std::fmt::Debug for SimService<M> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("SimService")
            .field("name", &self.core.desc.name)
            .field("instance", &self.core.desc.instance)
            .finish()
    }
}

impl<M: Model + Clone> SimService<M> {
    /// Prepares `model` for serving with `opts` (instance id, noise, seed).
    pub fn new(model: M, opts: SimOptions) -> Result<Self> {
        let instance = opts.instance.clone().unwrap_or_else(random_instance);
        check_chunk("instance", &instance)?;
        let name = model.name().to_string();
        let nx = model.state_dim();
        let sim = Simulator::new(
            model.clone(),
            &opts.noise,
            opts.seed,
            !opts.no_init_randomisation,
        )?;
        let (lo, hi) = model.action_bounds();
        let names = |v: &[&str]| v.iter().map(|s| s.to_string()).collect::<Vec<_>>();
        let desc = Description {
            name,
            instance: instance.clone(),
            kind: Kind::Builtin,
            state_dim: nx,
            obs_dim: nx,
            action_dim: model.action_dim(),
            dt: model.dt(),
            action_lo: lo,
            action_hi: hi,
            state_names: names(model.state_names()),
            obs_names: names(model.state_names()),
            action_names: names(model.action_names()),
            rollout: true,
            reward: false,
            // The process noise is drawn from the reset seed.
            deterministic: true,
        };
        Ok(Self {
            core: Core {
                dynamics: ModelDynamics(model.clone()),
                model,
                desc,
                sim: Mutex::new(sim),
                stats: Arc::new(ServerStats::default()),
            },
        })
    }
}

impl<M: Model> SimService<M> {
    /// What `describe` answers.
    pub fn description(&self) -> &Description {
        &self.core.desc
    }

    /// Request counts.
    pub fn stats(&self) -> &ServerStats {
        &self.core.stats
    }

    /// The reply frame to the request frame `bytes` that arrived on `channel`.
    pub fn answer(&self, channel: Channel, bytes: &[u8]) -> Vec<u8> {
        let c = &self.core;
        c.stats.requests.fetch_add(1, Ordering::Relaxed);
        let reply = catch_unwind(AssertUnwindSafe(|| c.handle(channel, bytes)))
            .unwrap_or_else(|p| {
                err(
                    ErrorCode::Internal,
                    format!(
                        "{}: the simulator failed on this request ({}); it keeps serving — please report this as a bug in hetbo",
                        channel.as_str(),
                        panic_text(p.as_ref())
                    ),
                )
            });
        if matches!(reply, Reply::Error(_)) {
            c.stats.errors.fetch_add(1, Ordering::Relaxed);
        }
        reply.encode()
    }
}

/// Serves built-in models over the protocol.
pub struct SimServer;

/// A running simulator; dropping it undeclares its queryables and token.
pub struct SimHandle {
    address: SimAddress,
    desc: Description,
    stats: Arc<ServerStats>,
    // Declared after the queryables so it disappears first on drop.
    _token: LivelinessToken,
    _queryables: Vec<Queryable<()>>,
}

impl std::fmt::Debug for SimHandle {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("SimHandle")
            .field("address", &self.address)
            .finish()
    }
}

impl SimHandle {
    /// The instance served.
    pub fn address(&self) -> &SimAddress {
        &self.address
    }
    /// What `describe` answers.
    pub fn description(&self) -> &Description {
        &self.desc
    }
    /// Request counts.
    pub fn stats(&self) -> &ServerStats {
        &self.stats
    }
}

/// A random 8-hex-digit instance id.
pub fn random_instance() -> String {
    format!("{:08x}", rand::random::<u32>())
}

impl SimServer {
    /// Declares the describe, reset, step and rollout queryables of `model`
    /// on `session`, then its liveliness token. Works on a simulator's own
    /// session (`hetbo sim`) and inside the runtime's session (the embedded
    /// default plant) alike.
    pub fn spawn<M: Model + Clone + 'static>(
        session: &Session,
        cfg: &LinkConfig,
        model: M,
        opts: SimOptions,
    ) -> Result<SimHandle> {
        let service = Arc::new(SimService::new(model, opts)?);
        let desc = service.description().clone();
        let keys = cfg.instance_keys(&desc.name, &desc.instance)?;
        let mut queryables = Vec::with_capacity(4);
        for (channel, ke) in [
            (Channel::Describe, &keys.describe),
            (Channel::Reset, &keys.reset),
            (Channel::Step, &keys.step),
            (Channel::Rollout, &keys.rollout),
        ] {
            let service = service.clone();
            let q = session
                .declare_queryable(ke.clone())
                .callback(move |query: Query| {
                    let bytes = query.payload().map(|p| p.to_bytes()).unwrap_or_default();
                    let reply = service.answer(channel, &bytes);
                    // A failed reply means the querier is gone; nothing to tell it.
                    let _ = query.reply(query.key_expr().clone(), reply).wait();
                })
                .wait()
                .map_err(|e| LinkError::zenoh(format!("declare queryable {ke}"), e))?;
            queryables.push(q);
        }
        let token = session
            .liveliness()
            .declare_token(keys.liveliness.clone())
            .wait()
            .map_err(|e| {
                LinkError::zenoh(format!("declare liveliness token {}", keys.liveliness), e)
            })?;
        Ok(SimHandle {
            address: SimAddress {
                name: desc.name.clone(),
                instance: desc.instance.clone(),
            },
            desc,
            stats: service.core.stats.clone(),
            _token: token,
            _queryables: queryables,
        })
    }
}
