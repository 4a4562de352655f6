-- Skid-steer robot on a circle at 0.2 m/s (paper §V-E): M = 50, T = 400,
-- σ_ε ∈ [0.3, 0.5], λ ∈ [0.01, 0.21]; MPPI rolls out the kinematic unicycle
-- while the plant is the (simulated or real) skid-steer robot. Noise model:
-- rational-quadratic kernel features, fitted by MAP; BO-hetero against
-- BO-homo, 3 trials each. Episodes last 20 s (1000 steps of 0.02 s) from a
-- fixed start.
local robot_circle = require("tasks.robot_circle")

-- Centres of the noise features (λ, σ_ε): the middle of the box, where the
-- paper found the noise concentrated, and four points around it.
local centres = {
  {0.11, 0.40},
  {0.06, 0.35}, {0.16, 0.35},
  {0.06, 0.45}, {0.16, 0.45},
}

return experiment{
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
      -- Log-Gaussian priors for positive hyper-parameters, Gaussian for β
      -- (paper §V-E footnote), in the GP's own units.
      priors = {
        signal = lognormal(0, 1),
        lengthscale = lognormal(-1, 1),
        z = lognormal(0, 1),
        zeta = lognormal(-2, 1),
        beta = normal(0, 2),
      },
    },
    bo{ name = "bo_homo", noise = homo() },
  },
  start = { lambda = 0.01, sigma = 0.3 },
  iterations = 20,
  episodes = 1,
  steps = 1000,
  trials = 3,
  seed = 1,
}
