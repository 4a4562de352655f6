-- Pendulum, the paper's pipeline (§V-B): a 12 × 12 grid over Table II's box
-- with 10 episodes per cell (1 440 episodes, `hetbo grid
-- scripts/experiments/pendulum.lua --points 12 --repeats 10`, saved as
-- data/pendulum_grid.csv) fits BO-hetero's noise model once — Legendre
-- polynomials up to degree 10 in λ and in σ_ε, the paper's degree — and BO
-- keeps it, with the GP's other hyper-parameters, fixed. Beside it the same
-- tuner learning its noise online from the replicates (no grid), BO-homo,
-- CMA-ES and random search, all from the same start point and, seed by
-- seed, the same episodes. The grid's episodes are not counted in any
-- method's budget: the tables in docs/results.md say so beside them.
local pendulum = require("tasks.pendulum")

return experiment{
  name = "pendulum",
  task = pendulum,
  plant = builtin("pendulum", { init = "random" }),
  model = "pendulum",
  mppi = mppi{ horizon = 10, rollouts = 10 },
  search_space = search_space{
    lambda = {1e-10, 1.2},
    sigma = {1e-10, 3.0},
  },
  -- preset = "paper": the paper's BO (UCB κ = 1.2, no output warp), not
  -- hetbo's default bo{} (docs/benchmark.md), so these runs stay the paper's.
  methods = {
    bo{ preset = "paper", name = "bo_hetero", noise = poly(3) },
    bo{ preset = "paper", name = "bo_hetero_grid", noise = prior("data/pendulum_grid.csv", { features = poly(10) }) },
    bo{ preset = "paper", name = "bo_homo", noise = homo() },
    cmaes{ sigma0 = 0.3, popsize = 2 },  -- the paper's population (§V-D)
    random{},
  },
  start = { lambda = 0.05, sigma = 0.1 },
  iterations = 20,
  episodes = 3,
  steps = 200,
  seed = 1,
}
