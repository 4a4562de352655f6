-- The skid-steer robot on its circle tuning λ, σ_v, σ_ω and the cost's
-- position, heading and control weights (d = 6): tasks/robot_circle_weights.lua,
-- whose return is the paper's cost (negated) whatever the weights. The
-- plant, model, MPPI sizes and start are experiments/robot_circle.lua's;
-- hetbo's default bo{} (SE-ARD, a design of 12 points at d = 6) against
-- BO-homo. Run it like robot_circle.lua, against robot_sim or a robot
-- (docs/robot.md).
local task = require("tasks.robot_circle_weights")

return experiment{
  task = task,
  plant = robot{ name = "skid_steer", period = 0.02 },
  model = "unicycle",
  mppi = mppi{ horizon = 400, rollouts = 50 },
  search_space = search_space{
    lambda = {0.01, 2.0},
    sigma = {{0.1, 1.0}, {0.1, 2.0}},
    params = {
      w_pos = {0.1, 100, scale = "log"},
      w_heading = {0, 2},
      w_ctrl = {0, 0.5},
    },
  },
  methods = {
    bo{ name = "bo_hetero" },
    bo{ name = "bo_homo", noise = homo() },
  },
  start = { lambda = 1.0, sigma1 = 0.1, sigma2 = 0.1, w_pos = 1, w_heading = 0, w_ctrl = 0 },
  iterations = 30,
  episodes = 1,
  steps = 1000,
  trials = 3,
  seed = 1,
}
