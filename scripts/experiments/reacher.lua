-- Reacher, modified reward (paper Table II: T = 10, M = 15,
-- λ ∈ [1e-10, 0.1], σ_ε ∈ [1e-10, 2.5]). The plant is the MuJoCo bridge
-- serving Gymnasium Reacher-v5; MPPI rolls out on its physics.
local reacher = require("tasks.reacher")

return experiment{
  task = reacher,
  plant = zenoh{ name = "reacher", timeout = 30, options = { env = "Reacher-v5" } },
  model = "plant",
  mppi = mppi{ horizon = 10, rollouts = 15 },
  search_space = search_space{
    lambda = {1e-10, 0.1},
    sigma = {1e-10, 2.5},
  },
  methods = {
    bo{ name = "bo_hetero" },  -- hetbo's default bo{} (docs/benchmark.md)
    bo{ name = "bo_homo", noise = homo() },  -- the same with constant noise
    cmaes{},  -- population 4 + ⌊3 ln d⌋, σ0 = 0.3 of each range
  },
  -- Every method starts at the same point (paper §V-D); on this reacher it
  -- is already in the optimum band (docs/results.md, reacher).
  start = { lambda = 0.005, sigma = 0.1 },
  iterations = 30,
  episodes = 3,
  steps = 50,   -- Reacher-v5's episode length
  seed = 1,
}
