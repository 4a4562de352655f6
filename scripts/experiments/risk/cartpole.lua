-- Cart-pole tuned for its bad days: every method aims at the 10th
-- percentile of one episode's return (objective = quantile(0.1)) from 5
-- episodes per point. BO-hetero reads it from its noise model,
-- q₀.₁(x) = f(x) + Φ⁻¹(0.1)·σ_ν(x) on the warped scale; BO-homo, CMA-ES and
-- random search are told each point's empirical 10th percentile.
--
-- Below σ_ε ≈ 0.7 the pole falls in some episodes and not others (returns
-- from −8 down to −4e4): settings with a good mean there can have terrible
-- bad days. An episode below −100 counts as a failure; the summary counts
-- them for every method (docs/results.md, "Tuning for the bad days").
-- The start is a safe, mediocre setting above that band.
local cartpole = require("tasks.cartpole")

return experiment{
  task = cartpole,
  plant = builtin("cartpole", { init = "random" }),
  model = "cartpole",
  mppi = mppi{ horizon = 10, rollouts = 100 },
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
  -- (cartpole-safe.lua refuses).
  safety = { min_return = -100 },
  start = { lambda = 1.0, sigma = 1.0 },
  iterations = 20,
  episodes = 5,
  steps = 200,
  seed = 1,
}
