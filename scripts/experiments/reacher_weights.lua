-- Reacher tuning its cost's distance and control weights beside λ and σ_ε
-- (d = 4): tasks/reacher_weights.lua, whose return is the paper's reward
-- whatever the weights. The plant, model, MPPI sizes, start and budget are
-- experiments/reacher.lua's (run it the same way, with
-- scripts/sim/mujoco_bridge.py --gym Reacher-v5); the iterations grow with
-- the dimension.
local reacher = require("tasks.reacher_weights")

return experiment{
  task = reacher,
  plant = zenoh{ name = "reacher", timeout = 30, options = { env = "Reacher-v5" } },
  model = "plant",
  mppi = mppi{ horizon = 10, rollouts = 15 },
  search_space = search_space{
    lambda = {1e-10, 0.1},
    sigma = {1e-10, 2.5},
    params = {
      w_dist = {0.1, 10, scale = "log"},
      w_ctrl = {0.001, 1, scale = "log"},
    },
  },
  methods = {
    bo{ name = "bo_hetero" },  -- hetbo's default bo{}: SE-ARD, 8 design points at d = 4
    bo{ name = "bo_homo", noise = homo() },
    cmaes{},
  },
  start = { lambda = 0.005, sigma = 0.1, w_dist = 1, w_ctrl = 0.01 },
  iterations = 40,
  episodes = 3,
  steps = 50,
  seed = 1,
}
