-- Half-Cheetah, modified reward (paper Table II: T = 14, M = 10,
-- λ ∈ [1e-10, 0.1], σ_ε ∈ [1e-10, 2.5]). The plant is the MuJoCo bridge
-- (scripts/sim/mujoco_bridge.py) serving Gymnasium HalfCheetah-v5; MPPI rolls
-- out on the same physics through the bridge's rollout service.
local half_cheetah = require("tasks.half_cheetah")

return experiment{
  task = half_cheetah,
  plant = zenoh{ name = "half_cheetah", timeout = 30, options = { env = "HalfCheetah-v5" } },
  model = "plant",
  mppi = mppi{ horizon = 14, rollouts = 10 },
  search_space = search_space{
    lambda = {1e-10, 0.1},
    sigma = {1e-10, 2.5},
  },
  methods = {
    bo{ name = "bo_hetero" },  -- hetbo's default bo{} (docs/benchmark.md)
    bo{ name = "bo_homo", noise = homo() },  -- the same with constant noise
    cmaes{},  -- population 4 + ⌊3 ln d⌋, σ0 = 0.3 of each range
  },
  -- Every method starts at the same poor point (paper §V-D).
  start = { lambda = 0.005, sigma = 0.1 },
  iterations = 30,
  episodes = 3,
  steps = 200,
  seed = 1,
}
