-- Reacher, the methods added to reacher-paper.lua's comparison on its own
-- episodes: the same start, budget, seeds and re-evaluation episodes (an
-- episode's seed is a function of the run's seed, the trial, the iteration
-- and the replicate, not of the method), so these rows pair seed by seed
-- with that run's. BO-hetero and BO-homo on Yeo–Johnson-warped returns
-- (`warp = "yeo_johnson"`): does the warp keep UCB off the σ_ε = 0 edge, and
-- is it the warp or the noise model that does it. `scripts/results_doc.py`
-- merges this run into the reacher's table (run_extra_summary.json); `scripts/reproduce.sh reacher` runs it after reacher-paper.lua.
local reacher = require("tasks.reacher")

return experiment{
  name = "reacher",
  task = reacher,
  plant = zenoh{ name = "reacher", timeout = 30, options = { env = "Reacher-v5" } },
  model = "plant",
  mppi = mppi{ horizon = 10, rollouts = 15 },
  search_space = search_space{
    lambda = {1e-10, 0.1},
    sigma = {1e-10, 2.5},
  },
  -- preset = "paper": the paper's BO (UCB κ = 1.2, no output warp), not
  -- hetbo's default bo{} (docs/benchmark.md), so these runs stay the paper's.
  methods = {
    bo{ preset = "paper", name = "bo_hetero_warp", noise = poly(3), warp = "yeo_johnson" },
    bo{ preset = "paper", name = "bo_homo_warp", noise = homo(), warp = "yeo_johnson" },
  },
  start = { lambda = 0.005, sigma = 1.5 },
  iterations = 30,
  episodes = 3,
  steps = 50,
  seed = 1,
}
