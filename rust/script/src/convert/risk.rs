//! `objective = …` and `safety = {…}` of `experiment{…}`: what every method
//! aims at over the episode distribution, and the failures safe
//! exploration stays out of (hetbo-opt's `risk`).

use super::{Obj, Reader};
use crate::error::Result;
use hetbo_opt::{Objective, Risk, Safety};

const OBJECTIVES: [&str; 4] = ["mean", "quantile", "mean_minus_std", "cvar"];

impl Reader<'_> {
    /// Reads the experiment's objective (the mean without one) and safety
    /// bound; `episodes` is n_r, which a spread statistic needs ≥ 2 of.
    pub(super) fn risk(&self, o: &mut Obj, episodes: usize) -> Result<Risk> {
        let objective = match o.opt("objective")? {
            None => Objective::Mean,
            Some(v) => {
                // Its keys are checked as the positional constructor's own.
                let mut a =
                    self.open(v, &OBJECTIVES, "experiment{…}.objective", &o.origin, false)?;
                let obj = match a.kind.as_str() {
                    "quantile" => Objective::Quantile { q: a.f64("q")? },
                    "mean_minus_std" => Objective::MeanMinusStd { k: a.f64("k")? },
                    "cvar" => Objective::Cvar {
                        alpha: a.f64("alpha")?,
                    },
                    _ => Objective::Mean,
                };
                obj.validate().map_err(|e| a.err("", e.to_string()))?;
                if episodes < obj.min_episodes() {
                    return Err(o.err(
                        "objective",
                        format!(
                            "{} is a statistic of each point's episodes and needs episodes ≥ {}, \
                             but episodes = {episodes}",
                            obj.label(),
                            obj.min_episodes()
                        ),
                    ));
                }
                obj
            }
        };
        let safety = match o.opt("safety")? {
            None => None,
            Some(v) => {
                let mut s =
                    self.open_raw(v, &["safety"], "experiment{…}.safety", &o.origin, true)?;
                s.check_keys(&["min_return", "probability"])?;
                // Without a probability, failures are counted and nothing
                // is refused.
                let safety = Safety {
                    min_return: s.f64("min_return")?,
                    probability: s.opt_f64("probability")?.unwrap_or(1.0),
                };
                safety
                    .validate()
                    .map_err(|e| o.err("safety", e.to_string()))?;
                Some(safety)
            }
        };
        Ok(Risk { objective, safety })
    }
}
