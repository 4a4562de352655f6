//! The episode loop: one episode of a [`Controller`] on a [`Plant`], for
//! every plant kind and every command that runs episodes (`hetbo run`,
//! `hetbo evaluate`, `hetbo episode`).
//!
//! The return convention is the one every hetbo command shares (and what a
//! user of the controller FMU sums): an episode's return is
//! Σ_t r(s_{t+1}, a_t, t), the task's reward of the observation after each
//! step (the plant's own reward when it computes one), constants included,
//! stopping after the first step whose observation the task's `done`
//! accepts or that the plant ends.

use crate::engine::{EpisodeError, EpisodeFailure, EpisodeOutcome};
use crate::plants::Plant;
use crate::task::TaskHost;
use hetbo_control::{ControlError, Controller, CostRef, RolloutModel};
use hetbo_script::ScriptError;

/// The reward and the end of an episode, step by step.
pub trait EpisodeTask {
    /// Reward of the step that took action `action` at step `t` to `obs`.
    fn reward(&self, obs: &[f64], action: &[f64], t: usize) -> Result<f64, ScriptError>;
    /// Whether the episode ends at `obs` (always `false` for a task
    /// without `done`).
    fn done(&self, obs: &[f64]) -> Result<bool, ScriptError>;
}

impl EpisodeTask for dyn TaskHost + '_ {
    fn reward(&self, obs: &[f64], action: &[f64], t: usize) -> Result<f64, ScriptError> {
        TaskHost::reward(self, obs, action, t)
    }
    fn done(&self, obs: &[f64]) -> Result<bool, ScriptError> {
        if self.spec().task.has_done {
            TaskHost::done(self, obs)
        } else {
            Ok(false)
        }
    }
}

impl EpisodeTask for hetbo_script::Experiment {
    fn reward(&self, obs: &[f64], action: &[f64], t: usize) -> Result<f64, ScriptError> {
        self.task().reward(obs, action, t)
    }
    fn done(&self, obs: &[f64]) -> Result<bool, ScriptError> {
        if self.spec.task.has_done {
            self.task().done(obs)
        } else {
            Ok(false)
        }
    }
}

/// A built-in model's shipped task: its Rust cost negated plus Table I's
/// constant, and no `done`.
impl EpisodeTask for hetbo_control::BuiltinTask {
    fn reward(&self, obs: &[f64], action: &[f64], _t: usize) -> Result<f64, ScriptError> {
        Ok(hetbo_control::BuiltinTask::reward(self, obs, action))
    }
    fn done(&self, _obs: &[f64]) -> Result<bool, ScriptError> {
        Ok(false)
    }
}

/// What an episode did, step by step, when asked ([`run`]'s `trace`).
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Trace {
    /// The state after reset.
    pub init: Vec<f64>,
    /// Action of each step.
    pub actions: Vec<Vec<f64>>,
    /// State after each step.
    pub states: Vec<Vec<f64>>,
    /// Reward of each step that counts towards the return.
    pub rewards: Vec<f64>,
    /// Wall time of each controller step (s).
    pub step_s: Vec<f64>,
}

impl From<ControlError> for EpisodeError {
    /// A rollout model whose link died loses the episode (another worker
    /// reruns it); anything else the controller refuses ends the run.
    fn from(e: ControlError) -> Self {
        match e {
            ControlError::ModelLost(_) => Self::lost(e),
            _ => Self::fatal(e),
        }
    }
}

fn fatal(e: ScriptError) -> EpisodeError {
    EpisodeError::fatal(e)
}

/// Runs one episode of at most `steps` steps: `plant.reset(seed)`, then
/// per step `a = controller.step(state)`, `plant.step(a)` and the task's
/// reward of the observation. A controller or task error goes through
/// [`Plant::abort`]; a finished episode through [`Plant::finish`]. With
/// `trace`, every step is recorded there.
pub fn run<P, R, C>(
    controller: &mut Controller<R, C>,
    plant: &mut P,
    task: &(impl EpisodeTask + ?Sized),
    seed: u64,
    steps: usize,
    mut trace: Option<&mut Trace>,
) -> Result<EpisodeOutcome, EpisodeError>
where
    P: Plant + ?Sized,
    R: RolloutModel,
    C: CostRef,
{
    let mut state = plant.reset(seed)?;
    if let Some(tr) = trace.as_deref_mut() {
        tr.init.clone_from(&state);
    }
    let mut g = 0.0;
    let mut taken = 0;
    // Once the task is done, a plant that keeps its own time is still
    // stepped, and nothing more counts.
    let mut counting = true;
    for t in 0..steps {
        let t0 = std::time::Instant::now();
        let a = match controller.step(&state) {
            Ok(a) => a.to_vec(),
            Err(e) => return Err(plant.abort(t, e.into())),
        };
        let step_s = t0.elapsed().as_secs_f64();
        let r = plant.step(&a)?;
        if counting {
            let reward = match r.reward {
                Some(v) => Ok(v),
                None => task.reward(&r.obs, &a, t).map_err(fatal),
            };
            let reward = match reward {
                Ok(v) if v.is_finite() => v,
                Ok(v) => {
                    let e = EpisodeFailure::Reward {
                        reward: v,
                        step: t,
                        state: String::new(),
                    }
                    .into();
                    return Err(plant.abort(t, e));
                }
                Err(e) => return Err(plant.abort(t, e)),
            };
            g += reward;
            taken = t + 1;
            if let Some(tr) = trace.as_deref_mut() {
                tr.rewards.push(reward);
            }
            let done = r.terminated
                || match task.done(&r.obs) {
                    Ok(d) => d,
                    Err(e) => return Err(plant.abort(t, fatal(e))),
                };
            counting = !done;
        }
        if let Some(tr) = trace.as_deref_mut() {
            tr.actions.push(a);
            tr.states.push(r.state.clone());
            tr.step_s.push(step_s);
        }
        state = r.state;
        if !counting && !plant.runs_past_done() {
            break;
        }
    }
    plant.finish()?;
    Ok(EpisodeOutcome {
        ret: g,
        steps: taken,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::error::PlantError;
    use crate::plants::Observed;
    use hetbo_mppi::builtin_costs::StateFnCost;
    use hetbo_mppi::{Builtin, Cost, Model, ModelDynamics, MppiParams};

    /// A pendulum stepped exactly, that counts what the loop asked of it.
    struct Counting {
        m: Builtin,
        state: Vec<f64>,
        steps: usize,
        finished: usize,
        aborted: Option<usize>,
        past_done: bool,
    }

    impl Counting {
        fn new(past_done: bool) -> Self {
            let m = Builtin::from_name("pendulum").expect("pendulum");
            Self {
                state: m.initial_state(),
                m,
                steps: 0,
                finished: 0,
                aborted: None,
                past_done,
            }
        }
    }

    impl Plant for Counting {
        fn reset(&mut self, _seed: u64) -> Result<Vec<f64>, PlantError> {
            self.state = self.m.initial_state();
            Ok(self.state.clone())
        }
        fn step(&mut self, action: &[f64]) -> Result<Observed, PlantError> {
            let mut next = vec![0.0; 2];
            self.m.step(&self.state, action, &mut next);
            self.state.clone_from(&next);
            self.steps += 1;
            Ok(Observed {
                obs: next.clone(),
                state: next,
                reward: None,
                terminated: false,
            })
        }
        fn finish(&mut self) -> Result<(), PlantError> {
            self.finished += 1;
            Ok(())
        }
        fn abort(&mut self, step: usize, error: EpisodeError) -> EpisodeError {
            self.aborted = Some(step);
            error
        }
        fn runs_past_done(&self) -> bool {
            self.past_done
        }
    }

    /// Reward t + 1 at step t; done from step `done_at` on; a reward
    /// error at step `fail_at`.
    struct Steps {
        done_at: usize,
        fail_at: usize,
        t: std::cell::Cell<usize>,
    }

    impl EpisodeTask for Steps {
        fn reward(&self, _obs: &[f64], _a: &[f64], t: usize) -> Result<f64, ScriptError> {
            self.t.set(t);
            if t == self.fail_at {
                return Err(ScriptError::Runtime {
                    location: "test.lua:1".into(),
                    function: "reward".into(),
                    message: "reward failed".into(),
                });
            }
            Ok(t as f64 + 1.0)
        }
        fn done(&self, _obs: &[f64]) -> Result<bool, ScriptError> {
            Ok(self.t.get() + 1 >= self.done_at)
        }
    }

    fn controller() -> Controller<ModelDynamics<Builtin>, Box<dyn Cost>> {
        let m = Builtin::from_name("pendulum").expect("pendulum");
        let p = MppiParams::new(0.5, vec![1.0], 8, 16)
            .validate(1)
            .expect("params");
        let cost: Box<dyn Cost> = Box::new(StateFnCost(|s: &[f64], _a: &[f64]| s[0] * s[0]));
        Controller::from_parts(p, 3, ModelDynamics(m), cost)
    }

    fn task(done_at: usize, fail_at: usize) -> Steps {
        Steps {
            done_at,
            fail_at,
            t: std::cell::Cell::new(0),
        }
    }

    #[test]
    fn the_return_stops_at_done_and_a_plant_with_its_own_time_runs_on() {
        let (mut lock, mut robot) = (Counting::new(false), Counting::new(true));
        let t = task(4, usize::MAX);
        let mut trace = Trace::default();
        let a = run(&mut controller(), &mut lock, &t, 1, 10, Some(&mut trace)).expect("episode");
        let b = run(&mut controller(), &mut robot, &t, 1, 10, None).expect("episode");
        // Rewards 1 + 2 + 3 + 4 over the 4 steps up to done, either way.
        assert_eq!((a.ret, a.steps), (10.0, 4));
        assert_eq!((b.ret, b.steps), (10.0, 4));
        assert_eq!((lock.steps, robot.steps), (4, 10));
        assert_eq!((lock.finished, robot.finished), (1, 1));
        assert_eq!(trace.rewards, [1.0, 2.0, 3.0, 4.0]);
        assert_eq!((trace.actions.len(), trace.states.len()), (4, 4));
        assert_eq!(
            trace.init,
            Builtin::from_name("pendulum").unwrap().initial_state()
        );
    }

    #[test]
    fn a_task_error_aborts_the_plant_and_ends_the_episode() {
        let mut p = Counting::new(true);
        let e = run(&mut controller(), &mut p, &task(100, 2), 1, 10, None).expect_err("fails");
        assert!(
            matches!(&e, EpisodeError::Fatal(m) if m.to_string().contains("reward failed")),
            "{e:?}"
        );
        assert_eq!((p.aborted, p.finished, p.steps), (Some(2), 0, 3));
    }

    #[test]
    fn a_controller_error_aborts_the_plant_at_its_step() {
        let p = Counting::new(false);
        let mut c = controller();
        // A NaN state: MPPI refuses it before the first step.
        struct Nan(Counting);
        impl Plant for Nan {
            fn reset(&mut self, s: u64) -> Result<Vec<f64>, PlantError> {
                self.0.reset(s).map(|_| vec![f64::NAN, 0.0])
            }
            fn step(&mut self, a: &[f64]) -> Result<Observed, PlantError> {
                self.0.step(a)
            }
            fn abort(&mut self, step: usize, error: EpisodeError) -> EpisodeError {
                self.0.abort(step, error)
            }
        }
        let mut nan = Nan(p);
        let e = run(&mut c, &mut nan, &task(100, usize::MAX), 1, 5, None).expect_err("NaN");
        assert!(matches!(e, EpisodeError::Fatal(_)), "{e:?}");
        assert_eq!((nan.0.aborted, nan.0.steps), (Some(0), 0));
    }
}
