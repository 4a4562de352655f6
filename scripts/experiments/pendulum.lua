-- Pendulum (paper Table II: T = 10, M = 10, λ ∈ [1e-10, 1.2], σ_ε ∈ [1e-10, 3]),
-- tuned with hetbo's default bo{} (docs/benchmark.md): UCB κ = 1.2 on
-- Yeo–Johnson-warped returns; noise features: Legendre polynomials of degree
-- 1–3 in λ and in σ_ε, 6 in all (the paper's degree-10 polynomial is 1-D).
-- On the built-in pendulum, in-process. The fit is MAP with hetbo's default
-- priors, refitted every iteration, and learns σ_ν from the spread of each
-- point's 3 episodes. Small on purpose: the default experiment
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
  tuner = bo{ noise = poly(3), init = 5 },  -- the default bo{}, spelled out
  -- Every method starts at the same poor point (paper §V-D).
  start = { lambda = 0.05, sigma = 0.1 },
  iterations = 20,
  episodes = 3,   -- n_r
  steps = 200,    -- n_e (Pendulum-v1's episode length)
  seed = 1,
}
