-- Cart-pole balance (paper Table I, after Gardner et al.):
--   r(s, a) = −(s₁² + 500 sin²s₃ + s₂² + s₄²)
-- State of the built-in cart-pole (rust/mppi/src/models.rs, Gymnasium
-- CartPole-v1 with a continuous force): s = {x, ẋ, θ, θ̇}, θ = 0 upright.
-- The reward is highest (0) at the centre, upright, at rest.
local sin = math.sin

return task{
  name = "cartpole",
  obs_dim = 4,
  action_dim = 1,
  action_bounds = {-10, 10},
  obs_names = {"x", "x_dot", "theta", "theta_dot"},
  reward = function(s, a, t)
    local st = sin(s[3])
    return -(s[1] * s[1] + 500 * st * st + s[2] * s[2] + s[4] * s[4])
  end,
}
