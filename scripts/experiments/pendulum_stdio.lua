-- The README's pendulum experiment on MuJoCo's pendulum (models/pendulum.xml,
-- the built-in model's twin) served over standard input and output by
-- scripts/sim/stdio_mujoco.py: a plant that is a child process, no Zenoh
-- (docs/protocol.md, "Plants over standard input and output"). Run it from
-- the repository root after scripts/setup_venv.sh. MPPI rolls out the
-- built-in pendulum; the reset spread is the model file's (U(±π), U(±1)),
-- drawn by numpy, so the episodes are not the built-in plant's.
local pendulum = require("tasks.pendulum")

return experiment{
  task = pendulum,
  plant = plant("stdio", { command = ".venv/bin/python scripts/sim/stdio_mujoco.py models/pendulum.xml" }),
  model = "pendulum",
  mppi = mppi{ horizon = 10, rollouts = 10 },
  -- The paper's intervals start at 1e-10 to keep λ and σ_ε strictly positive.
  search_space = search_space{
    lambda = {1e-10, 1.2},
    sigma = {1e-10, 3.0},
  },
  tuner = bo{},
  -- Every method starts at the same poor point (paper §V-D).
  start = { lambda = 0.05, sigma = 0.1 },
  iterations = 20,
  episodes = 3,   -- n_r
  steps = 200,    -- n_e (Pendulum-v1's episode length)
  seed = 1,
}
