-- Reacher, the paper's pipeline (§V-B), through the MuJoCo bridge
-- (`.venv/bin/python scripts/sim/mujoco_bridge.py --gym Reacher-v5`): a 12 × 12
-- grid over Table II's box
-- with 10 episodes per cell (1 440 episodes, `hetbo grid
-- scripts/experiments/reacher.lua --points 12 --repeats 10`, saved as
-- data/reacher_grid.csv) fits BO-hetero's noise model once — Legendre
-- polynomials up to degree 10 in λ and in σ_ε, the paper's degree — and BO
-- keeps it, with the GP's other hyper-parameters, fixed. Beside it the same
-- tuner learning its noise online from the replicates (no grid), BO-homo,
-- CMA-ES and random search, all from the same start point and, seed by
-- seed, the same episodes. The grid's episodes are not counted in any
-- method's budget: the tables in docs/results.md say so beside them.
--
-- The start is a poor setting (σ_ε = 1.5: the arm flails, one episode's
-- spread is 5–12), so the comparison asks the paper's question, how fast
-- each method finds the band near σ_ε ≈ 0.1. reacher.lua starts there.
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
    bo{ preset = "paper", name = "bo_hetero", noise = poly(3) },
    bo{ preset = "paper", name = "bo_hetero_grid", noise = prior("data/reacher_grid.csv", { features = poly(10) }) },
    bo{ preset = "paper", name = "bo_homo", noise = homo() },
    cmaes{ sigma0 = 0.3, popsize = 2 },  -- the paper's population (§V-D)
    random{},
  },
  start = { lambda = 0.005, sigma = 1.5 },
  iterations = 30,
  episodes = 3,
  steps = 50,
  seed = 1,
}
