-- Reacher (tasks/reacher.lua) with the cost's distance and control weights
-- as parameters, for tuning them beside λ and σ_ε:
--   r(s, a; p) = −w_dist · distance − w_ctrl ‖a‖²
-- At w_dist = 1 and w_ctrl = 0.01 it is tasks/reacher.lua's reward (the
-- paper's). The episode's return is that reward whatever the weights
-- (`score`), so every setting is measured by the same yardstick.
-- Observation and actions: tasks/reacher.lua's (Gymnasium Reacher-v5).
local sqrt = math.sqrt

return task{
  name = "reacher_weights",
  obs_dim = 10,
  action_dim = 2,
  action_bounds = {-1, 1},
  obs_names = {"cos_q1", "cos_q2", "sin_q1", "sin_q2", "target_x", "target_y",
    "q1_dot", "q2_dot", "dx", "dy"},
  params = { w_dist = 1, w_ctrl = 0.01 },
  reward = function(s, a, t, p)
    local distance = sqrt(s[9] * s[9] + s[10] * s[10])
    return -p.w_dist * distance - p.w_ctrl * (a[1] * a[1] + a[2] * a[2])
  end,
  score = function(s, a, t)
    local distance = sqrt(s[9] * s[9] + s[10] * s[10])
    return -distance - 0.01 * (a[1] * a[1] + a[2] * a[2])
  end,
}
