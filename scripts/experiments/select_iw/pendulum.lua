-- Stage 1b of docs/benchmark.md: does a learnt input warp make a better
-- default bo{}? The default as it was against the same with
-- input_warp = "kumaraswamy", on pendulum with its experiment's budget, on the
-- development seeds 1000–1019 (`hetbo run … --first-seed 1000 --seeds 20
-- --reevaluate 30`), disjoint from the benchmark's seeds. The candidates and
-- the rule were fixed in docs/benchmark.md before the run.
local pendulum = require("tasks.pendulum")

return experiment{
  name = "select_iw_pendulum",
  task = pendulum,
  plant = builtin("pendulum", { init = "random" }),
  model = "pendulum",
  mppi = mppi{ horizon = 10, rollouts = 10 },
  search_space = search_space{
    lambda = {1e-10, 1.2},
    sigma = {1e-10, 3.0},
  },
  methods = {
    bo{ name = "ucb_warp", noise = poly(3), acquisition = ucb(1.2), warp = "yeo_johnson", input_warp = "none" },  -- the default before this stage
    bo{ name = "ucb_warp_iw", noise = poly(3), acquisition = ucb(1.2), warp = "yeo_johnson", input_warp = "kumaraswamy" },
  },
  start = { lambda = 0.05, sigma = 0.1 },
  iterations = 20,
  episodes = 3,
  steps = 200,
  seed = 1,
}
