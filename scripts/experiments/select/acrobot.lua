-- Which BO configuration should `bo{}` be? The candidates on acrobot, run on
-- development seeds 1000–1019 (`hetbo run … --first-seed 1000 --seeds 20
-- --reevaluate 30`), disjoint from the benchmark's seeds 0–49, so the
-- benchmark does not grade the configuration on the seeds that chose it.
-- docs/benchmark.md states the candidates and the rule fixed before the run.
local acrobot = require("tasks.acrobot")

return experiment{
  name = "select_acrobot",
  task = acrobot,
  plant = builtin("acrobot", { init = "random" }),
  model = "acrobot",
  mppi = mppi{ horizon = 8, rollouts = 30 },
  search_space = search_space{
    lambda = {1e-10, 1.2},
    sigma = {1e-10, 10.0},
  },
  methods = {
    bo{ name = "ucb", noise = poly(3), acquisition = ucb(1.2), warp = "none" },
    bo{ name = "ucb_warp", noise = poly(3), acquisition = ucb(1.2), warp = "yeo_johnson" },
    bo{ name = "aei_warp", noise = poly(3), acquisition = aei(), warp = "yeo_johnson" },
    bo{ name = "logei_warp", noise = poly(3), acquisition = ei(), warp = "yeo_johnson" },
    bo{ name = "homo_ucb_warp", noise = homo(), acquisition = ucb(1.2), warp = "yeo_johnson" },
    bo{ name = "homo_logei_warp", noise = homo(), acquisition = ei(), warp = "yeo_johnson" },
  },
  start = { lambda = 0.05, sigma = 0.1 },
  iterations = 30,
  episodes = 3,
  steps = 200,
  seed = 1,
}
