-- Pendulum (paper Table II: T = 10, M = 10, λ ∈ [1e-10, 1.2], σ_ε ∈ [1e-10, 3]),
-- tuned with BO-hetero (UCB κ = 1.2, degree-10 polynomial noise features) on the
-- built-in pendulum, in-process. Small on purpose: the default experiment
-- (`cargo run --release -- run scripts/experiments/pendulum.lua`).
local pendulum = require("tasks.pendulum")

return experiment{
  task = pendulum,
  plant = builtin("pendulum", { init = "random" }),
  model = "pendulum",
  mppi = mppi{ horizon = 10, rollouts = 10 },
  -- The paper's intervals start at 1e-10 to keep λ and σ_ε strictly positive.
  search_space = search_space{
    lambda = {1e-10, 1.2},
    sigma = {1e-10, 3.0},
  },
  tuner = bo{ acquisition = ucb(1.2), noise = poly(10), fit = "ml", init = 5 },
  iterations = 20,
  episodes = 3,   -- n_r
  steps = 200,    -- n_e (Pendulum-v1's episode length)
  seed = 1,
}
