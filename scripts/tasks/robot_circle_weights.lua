-- The skid-steer robot on its circle (tasks/robot_circle.lua) with the
-- cost's weights as parameters, for tuning them beside λ and σ_ε:
--   c(s, a; p) = √(w_pos d² + (v_r − v)²) + w_heading (1 − cos(ψ − ψ_c))
--                + w_ctrl (a_v² + a_ω²),
-- d the distance to the circle, ψ_c the heading of the circle's tangent
-- (counter-clockwise) at the robot's position. At w_pos = 1 and the other
-- weights 0 it is tasks/robot_circle.lua's cost. The episode's return is
-- that paper cost's negative whatever the weights (`score`), so every
-- setting is measured by the same yardstick.
local sqrt, cos, atan2 = math.sqrt, math.cos, math.atan2
local RADIUS, V_REF = 1.0, 0.2

local function paper_cost(s)
  local d = sqrt(s[1] * s[1] + s[2] * s[2]) - RADIUS
  local dv = V_REF - s[4]
  return sqrt(d * d + dv * dv)
end

return task{
  name = "robot_circle_weights",
  obs_dim = 5,
  action_dim = 2,
  action_bounds = {{-1, -2}, {1, 2}},
  obs_names = {"x", "y", "yaw", "v", "omega"},
  params = { w_pos = 1, w_heading = 0, w_ctrl = 0 },
  cost = function(s, a, t, p)
    local d = sqrt(s[1] * s[1] + s[2] * s[2]) - RADIUS
    local dv = V_REF - s[4]
    local tangent = atan2(s[2], s[1]) + 1.5707963267948966
    return sqrt(p.w_pos * d * d + dv * dv) + p.w_heading * (1 - cos(s[3] - tangent))
      + p.w_ctrl * (a[1] * a[1] + a[2] * a[2])
  end,
  score = function(s, a, t)
    return -paper_cost(s)
  end,
}
