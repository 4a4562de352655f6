-- The robot analogue's comparison (paper §V-E, Q2): the skid-steer robot of
-- scripts/sim/robot_sim.py on its lockstep clock follows the circle, and
-- BO-hetero with the paper's rational-quadratic noise features (learnt
-- online, and fitted once on the grid's episodes), BO-homo,
-- CMA-ES and random search each tune λ and σ_ε from the same poor start,
-- trial by trial on the same episode seeds. On the lockstep robot_sim,
-- which resets to one exact pose and seeds its odometry noise with the
-- episode's seed (the reset query carries it), an episode is a function of
-- its seed; on a real robot only the controller's noise is.
-- `scripts/reproduce.sh robot_circle` starts the robot with a lagged, noisy
-- localiser (ROBOT_ARGS) and writes the pubsub.toml that reaches it. The
-- box is robot_circle.lua's, wider than Table II's, which holds no unstable
-- setting on this robot. One 1 000-step episode per iteration, as on the
-- paper's robot.
local robot_circle = require("tasks.robot_circle")

local centres = {
  {1.0, 0.55},
  {0.5, 0.325}, {1.5, 0.325},
  {0.5, 0.775}, {1.5, 0.775},
}

return experiment{
  name = "robot_circle",
  task = robot_circle,
  plant = robot{ name = "skid_steer", period = 0.02 },
  model = "unicycle",
  mppi = mppi{ horizon = 400, rollouts = 50 },
  search_space = search_space{
    lambda = {0.01, 2.0},
    sigma = {0.1, 1.0},
  },
  -- preset = "paper": the paper's BO (UCB κ = 1.2, no output warp), not
  -- hetbo's default bo{} (docs/benchmark.md), so these runs stay the paper's.
  methods = {
    bo{
      preset = "paper",
      name = "bo_hetero",
      noise = kernel_features{ kernel = "rq", centres = centres, lengthscale = {0.5, 0.225}, alpha = 1.0 },
      fit = "map",
      priors = {
        signal = lognormal(0, 1),
        lengthscale = lognormal(-1, 1),
        z = lognormal(0, 1),
        zeta = lognormal(-2, 1),
        beta = normal(0, 2),
      },
    },
    -- The paper's pipeline: the noise model fitted once on the grid's
    -- episodes (`hetbo grid scripts/experiments/robot_circle.lua`, RQ
    -- features with learnt centres) and kept fixed.
    bo{
      preset = "paper",
      name = "bo_hetero_grid",
      noise = prior("data/robot_circle_grid.csv", { features = kernel_features{ kernel = "rq", centres = 5 } }),
    },
    bo{ preset = "paper", name = "bo_homo", noise = homo() },
    cmaes{ sigma0 = 0.3, popsize = 2 },  -- the paper's population (§V-D)
    random{},
  },
  start = { lambda = 1.0, sigma = 0.1 },
  iterations = 20,
  episodes = 1,
  steps = 1000,
  trials = 5,
  seed = 1,
}
