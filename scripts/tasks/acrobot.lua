-- Acrobot swing-up (paper Table I, after Wang et al. 2019).
--
-- State of the built-in acrobot (rust/mppi/src/models.rs, Gymnasium
-- Acrobot-v1): s = {θ₁, θ₂, θ̇₁, θ̇₂}, θ₁ = 0 hanging straight down, θ₂ the
-- elbow angle relative to link 1.
--
-- Table I prints r = cos s₁ − cos(s₁ + s₂). In this convention that is not
-- a swing-up reward: it is 0 upright and 2 with the arm folded. The reward
-- the paper describes ("the expected time the pendulum stays in an upright
-- position") is the height of the tip above the pivot, in link lengths,
--   r(s, a) = −cos θ₁ − cos(θ₁ + θ₂)  ∈ [−2, 2],
-- which is Gymnasium's own tip-height expression; it equals Table I's
-- formula once θ₁ is measured from upright (θ₁ ↦ θ₁ − π) up to the sign of
-- its second term. We use the tip height: highest (2) upright, lowest (−2)
-- hanging down (checked in rust/script/tests/script/tasks.rs).
local cos = math.cos

return task{
  name = "acrobot",
  obs_dim = 4,
  action_dim = 1,
  action_bounds = {-1, 1},
  obs_names = {"theta1", "theta2", "theta1_dot", "theta2_dot"},
  reward = function(s, a, t)
    return -cos(s[1]) - cos(s[1] + s[2])
  end,
}
