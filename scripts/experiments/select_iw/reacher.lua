-- Stage 1b of docs/benchmark.md on the MuJoCo reacher (reacher.lua's
-- budget), development seeds 1000–1019, disjoint from stage 2c's 0–19.
-- Needs `.venv/bin/python scripts/sim/mujoco_bridge.py --gym Reacher-v5`.
local reacher = require("tasks.reacher")

return experiment{
  name = "select_iw_reacher",
  task = reacher,
  plant = zenoh{ name = "reacher", timeout = 30, options = { env = "Reacher-v5" } },
  model = "plant",
  mppi = mppi{ horizon = 10, rollouts = 15 },
  search_space = search_space{
    lambda = {1e-10, 0.1},
    sigma = {1e-10, 2.5},
  },
  methods = {
    bo{ name = "ucb_warp", noise = poly(3), acquisition = ucb(1.2), warp = "yeo_johnson", input_warp = "none" },  -- the default before this stage
    bo{ name = "ucb_warp_iw", noise = poly(3), acquisition = ucb(1.2), warp = "yeo_johnson", input_warp = "kumaraswamy" },
  },
  -- Every method starts at the same point (paper §V-D); on this reacher it
  -- is already in the optimum band (docs/results.md, reacher).
  start = { lambda = 0.005, sigma = 0.1 },
  iterations = 30,
  episodes = 3,
  steps = 50,   -- Reacher-v5's episode length
  seed = 1,
}
