-- Skid-steer robot on a circle at 0.2 m/s (paper §V-E): M = 50, T = 400;
-- MPPI rolls out the kinematic unicycle while the plant is the (simulated
-- or real) skid-steer robot. Noise model: rational-quadratic kernel
-- features, fitted by MAP; BO-hetero against BO-homo, 3 trials each.
-- Episodes last 20 s (1000 steps of 0.02 s) from a fixed start.
--
-- The box is wider than Table II's (λ ∈ [0.01, 0.21], σ_ε ∈ [0.3, 0.5]):
-- on robot_sim that box holds no unstable setting and its returns are
-- homoscedastic (docs/results.md), while up to λ = 2 and down to σ_ε = 0.1
-- MPPI's weights flatten against weak exploration and one episode's spread
-- grows from ≈ 15 to > 100 (4 × 4 × 5 grids, with and without odometry lag).
-- The start (λ = 1, σ_ε = 0.1) is in that poor region.
local robot_circle = require("tasks.robot_circle")

-- Centres of the noise features (λ, σ_ε): the middle of the box and four
-- points around it, a quarter of the box from it; the lengthscales are a
-- quarter of the box's sides.
local centres = {
  {1.0, 0.55},
  {0.5, 0.325}, {1.5, 0.325},
  {0.5, 0.775}, {1.5, 0.775},
}

return experiment{
  task = robot_circle,
  plant = robot{ name = "skid_steer", period = 0.02 },
  model = "unicycle",
  mppi = mppi{ horizon = 400, rollouts = 50 },
  search_space = search_space{
    lambda = {0.01, 2.0},
    sigma = {0.1, 1.0},
  },
  methods = {
    bo{
      name = "bo_hetero",
      noise = kernel_features{ kernel = "rq", centres = centres, lengthscale = {0.5, 0.225}, alpha = 1.0 },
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
  start = { lambda = 1.0, sigma = 0.1 },
  iterations = 20,
  episodes = 1,
  steps = 1000,
  trials = 3,
  seed = 1,
}
