-- Skid-steer robot following a circle at a set speed (paper §V-E):
--   c(s) = √(d² + (v_r − v)²),  v_r = 0.2 m/s,
-- with d the distance to the circle (the "edge of the circle") and v the
-- robot's forward speed.
--
-- Observation: the built-in unicycle's state (rust/mppi/src/models.rs),
-- s = {x, y, ψ, v, ω}: position (m) in the circle's frame, heading (rad),
-- forward speed (m/s) and yaw rate (rad/s). Actions {v, ω} in
-- [-1, 1] m/s × [-2, 2] rad/s. The circle is centred at the origin with
-- radius `params.radius`.
local sqrt = math.sqrt
local params = { radius = 1.0, v_ref = 0.2 }

return task{
  name = "robot_circle",
  obs_dim = 5,
  action_dim = 2,
  action_bounds = {{-1, -2}, {1, 2}},
  obs_names = {"x", "y", "yaw", "v", "omega"},
  params = params,
  cost = function(s, a, t)
    local d = sqrt(s[1] * s[1] + s[2] * s[2]) - params.radius
    local dv = params.v_ref - s[4]
    return sqrt(d * d + dv * dv)
  end,
}
