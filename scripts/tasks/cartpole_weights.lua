-- Cart-pole with its cost weights as parameters (`p`), for tuning them
-- beside λ and σ_ε. The defaults are tasks/cartpole.lua's weights, so at
-- the defaults MPPI costs exactly what it costs there:
--   r(s, a; p) = −(w_pos s₁² + w_angle sin²s₃ + w_vel s₂² + w_omega s₄²)
-- The episode's return is the paper's reward whatever the weights
-- (`score`), so every setting is measured by the same yardstick.
local sin = math.sin

return task{
  name = "cartpole_weights",
  obs_dim = 4,
  action_dim = 1,
  action_bounds = {-10, 10},
  obs_names = {"x", "x_dot", "theta", "theta_dot"},
  params = { w_pos = 1, w_angle = 500, w_vel = 1, w_omega = 1 },
  reward = function(s, a, t, p)
    local st = sin(s[3])
    return -(p.w_pos * s[1] * s[1] + p.w_angle * st * st + p.w_vel * s[2] * s[2] + p.w_omega * s[4] * s[4])
  end,
  score = function(s, a, t)
    local st = sin(s[3])
    return -(s[1] * s[1] + 500 * st * st + s[2] * s[2] + s[4] * s[4])
  end,
}
