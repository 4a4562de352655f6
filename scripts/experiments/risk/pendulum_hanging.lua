-- The pendulum swung up from hanging still (s = [π, 0], no random start),
-- tuned for its bad days: every method aims at the 10th percentile of one
-- episode's return (objective = quantile(0.1)) from 5 episodes per point.
-- BO-hetero reads it from its noise model, q₀.₁(x) = f(x) + Φ⁻¹(0.1)·σ_ν(x)
-- on the warped scale; BO-homo, CMA-ES and random search are told each
-- point's empirical 10th percentile.
--
-- An episode below 765 000 is a failure: the pendulum never swung up. The
-- bound is the widest gap in the 1 440 episode returns of a 12 × 12 grid
-- with 10 episodes a cell (762 635 to 769 181; docs/results/risk/runs/
-- pendulum_hanging-grid), fixed before the tuning runs. The start is the
-- same safe, mediocre setting as cart-pole's.
local pendulum = require("tasks.pendulum")

return experiment{
  task = pendulum,
  plant = builtin("pendulum", { init = "nominal" }),
  model = "pendulum",
  mppi = mppi{ horizon = 10, rollouts = 10 },
  search_space = search_space{
    lambda = {1e-10, 1.2},
    sigma = {1e-10, 3.0},
  },
  methods = {
    bo{ name = "bo_hetero" },
    bo{ name = "bo_homo", noise = homo() },
    cmaes{},
    random{},
  },
  objective = quantile(0.1),
  -- Failures are counted; without a probability nothing is refused
  -- (pendulum_hanging-safe.lua refuses).
  safety = { min_return = 765000 },
  start = { lambda = 1.0, sigma = 1.0 },
  iterations = 20,
  episodes = 5,
  steps = 200,
  seed = 1,
}
