-- Pendulum swing-up and balance (paper Table I, after Gardner et al.):
--   r(s, a) = −(50 (cos θ − 1)² + θ̇²) + 4000
-- State of the built-in pendulum (rust/mppi/src/models.rs, Gymnasium
-- Pendulum-v1): s = {θ, θ̇}, θ = 0 upright, counter-clockwise positive.
-- The reward is highest (4000) upright at rest and lowest hanging down.
local cos = math.cos

return task{
  name = "pendulum",
  obs_dim = 2,
  action_dim = 1,
  action_bounds = {-2, 2},
  obs_names = {"theta", "theta_dot"},
  reward = function(s, a, t)
    local c = cos(s[1]) - 1
    return -(50 * c * c + s[2] * s[2]) + 4000
  end,
}
