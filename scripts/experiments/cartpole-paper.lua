-- Cart-pole, the paper's pipeline (§V-B): a 12 × 12 grid over Table II's box
-- with 10 episodes per cell (1 440 episodes, `hetbo grid
-- scripts/experiments/cartpole.lua --points 12 --repeats 10`, saved as
-- data/cartpole_grid.csv) fits BO-hetero's noise model once — Legendre
-- polynomials up to degree 10 in λ and in σ_ε, the paper's degree — and BO
-- keeps it, with the GP's other hyper-parameters, fixed. Beside it the same
-- tuner learning its noise online from the replicates (no grid), BO-homo,
-- CMA-ES and random search, all from the same start point and, seed by
-- seed, the same episodes. The grid's episodes are not counted in any
-- method's budget: the tables in docs/results.md say so beside them.
-- The `_warp` variants model Yeo–Johnson-warped returns (docs/scripting.md):
-- the cliff below σ_ε ≈ 0.3 (−40 000 beside a plateau near −5) is a few
-- units deep on that scale, so the GP need not call it noise.
local cartpole = require("tasks.cartpole")

return experiment{
  name = "cartpole",
  task = cartpole,
  plant = builtin("cartpole", { init = "random" }),
  model = "cartpole",
  mppi = mppi{ horizon = 10, rollouts = 100 },
  search_space = search_space{
    lambda = {1e-10, 1.2},
    sigma = {1e-10, 3.0},
  },
  -- preset = "paper": the paper's BO (UCB κ = 1.2, no output warp), not
  -- hetbo's default bo{} (docs/benchmark.md), so these runs stay the paper's.
  methods = {
    bo{ preset = "paper", name = "bo_hetero", noise = poly(3) },
    bo{ preset = "paper", name = "bo_hetero_grid", noise = prior("data/cartpole_grid.csv", { features = poly(10) }) },
    bo{ preset = "paper", name = "bo_hetero_warp", noise = poly(3), warp = "yeo_johnson" },
    bo{ preset = "paper", name = "bo_hetero_grid_warp", noise = prior("data/cartpole_grid.csv", { features = poly(10) }), warp = "yeo_johnson" },
    bo{ preset = "paper", name = "bo_homo", noise = homo() },
    cmaes{ sigma0 = 0.3, popsize = 2 },  -- the paper's population (§V-D)
    random{},
  },
  start = { lambda = 0.05, sigma = 0.1 },
  iterations = 30,
  episodes = 3,
  steps = 200,
  seed = 1,
}
