-- Half-Cheetah running, modified as in the paper (§V-A, Table I):
--   r(s, a) = ẋ − 0.01 ‖a‖² − |inclination|,
-- and the episode ends once |inclination| > π/2 (the cheetah flipped).
--
-- Observation: Gymnasium HalfCheetah-v5 (exclude_current_positions = true),
-- 17 entries, as the MuJoCo bridge serves it (1-based Lua indices):
--    1 rootz            body height (m)
--    2 rooty            body pitch angle = the inclination (rad)
--    3..8               bthigh, bshin, bfoot, fthigh, fshin, ffoot angles
--    9 rootx velocity   ẋ, forward speed (m/s)
--   10 rootz velocity
--   11 rooty velocity   pitch rate
--   12..17             joint angular velocities
-- Actions: 6 joint torques in [-1, 1].
-- The paper writes "− inclination"; a signed pitch would reward rearing up
-- as much as it punishes diving, so we penalise its magnitude.
local abs, pi = math.abs, math.pi

return task{
  name = "half_cheetah",
  obs_dim = 17,
  action_dim = 6,
  action_bounds = {-1, 1},
  obs_names = {"rootz", "rooty", "bthigh", "bshin", "bfoot", "fthigh", "fshin", "ffoot",
    "rootx_dot", "rootz_dot", "rooty_dot", "bthigh_dot", "bshin_dot", "bfoot_dot",
    "fthigh_dot", "fshin_dot", "ffoot_dot"},
  reward = function(s, a, t)
    local ctrl = a[1] * a[1] + a[2] * a[2] + a[3] * a[3] + a[4] * a[4] + a[5] * a[5] + a[6] * a[6]
    return s[9] - 0.01 * ctrl - abs(s[2])
  end,
  done = function(s)
    return abs(s[2]) > pi / 2
  end,
}
