-- Reacher, modified as in the paper (§V-A, Table I):
--   r(s, a) = −distance − 0.01 ‖a‖²
-- (the Gymnasium reward weighs the control 1.0; the paper lowers it so the
-- distance to the target dominates).
--
-- Observation: Gymnasium Reacher-v5, 10 entries, as the MuJoCo bridge
-- serves it (1-based Lua indices):
--    1, 2   cos q₁, cos q₂        joint angles
--    3, 4   sin q₁, sin q₂
--    5, 6   target x, y (m)
--    7, 8   q̇₁, q̇₂ (rad/s)
--    9, 10  fingertip − target, x and y (m)
-- Actions: 2 joint torques in [-1, 1].
local sqrt = math.sqrt

return task{
  name = "reacher",
  obs_dim = 10,
  action_dim = 2,
  action_bounds = {-1, 1},
  obs_names = {"cos_q1", "cos_q2", "sin_q1", "sin_q2", "target_x", "target_y",
    "q1_dot", "q2_dot", "dx", "dy"},
  reward = function(s, a, t)
    local distance = sqrt(s[9] * s[9] + s[10] * s[10])
    return -distance - 0.01 * (a[1] * a[1] + a[2] * a[2])
  end,
}
