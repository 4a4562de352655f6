-- The robot analogue's comparison (paper §V-E, Q2): the skid-steer robot of
-- scripts/sim/robot_sim.py on its lockstep clock follows the circle, and
-- BO-hetero with the paper's rational-quadratic noise features centred in
-- Table II's box, BO-homo, CMA-ES and random search each tune λ and σ_ε
-- from the same poor start, trial by trial on the same episode seeds (on
-- the lockstep robot_sim, which resets to one exact pose, an episode is a
-- function of its seed; on a real robot only the controller's noise is).
-- `scripts/reproduce.sh robot_circle` starts the robot and writes the
-- pubsub.toml that reaches it. No grid variant: the grid found no
-- heteroscedasticity on this robot (docs/results.md), so there is no noise
-- model to carry over, and one 1 000-step episode per iteration, as on the
-- paper's robot.
local robot_circle = require("tasks.robot_circle")

local centres = {
  {0.11, 0.40},
  {0.06, 0.35}, {0.16, 0.35},
  {0.06, 0.45}, {0.16, 0.45},
}

return experiment{
  name = "robot_circle",
  task = robot_circle,
  plant = robot{ name = "skid_steer", period = 0.02 },
  model = "unicycle",
  mppi = mppi{ horizon = 400, rollouts = 50 },
  search_space = search_space{
    lambda = {0.01, 0.21},
    sigma = {0.3, 0.5},
  },
  methods = {
    bo{
      name = "bo_hetero",
      noise = kernel_features{ kernel = "rq", centres = centres, lengthscale = {0.05, 0.1}, alpha = 1.0 },
      fit = "map",
      priors = {
        signal = lognormal(0, 1),
        lengthscale = lognormal(-1, 1),
        z = lognormal(0, 1),
        zeta = lognormal(-2, 1),
        beta = normal(0, 2),
      },
    },
    bo{ name = "bo_homo", noise = homo() },
    cmaes{ sigma0 = 0.3 },
    random{},
  },
  start = { lambda = 0.01, sigma = 0.3 },
  iterations = 20,
  episodes = 1,
  steps = 1000,
  trials = 5,
  seed = 1,
}
