<!--
  hetbo pendulum: the MuJoCo twin of hetbo-mppi's built-in Pendulum
  (rust/mppi/src/models.rs, = Gymnasium Pendulum-v1).

  Built-in model: θ̈ = 3g/(2l)·sin θ + 3/(m l²)·u, g = 10, m = 1, l = 1,
  θ = 0 upright, semi-implicit Euler with dt = 0.05 s, |u| ≤ 2.
  That is a uniform rod of mass m and length l pivoting at one end:
  I_pivot = m l²/3 and gravity acts at l/2. Here:
    * explicit <inertial>: mass 1 at 0.5 along the rod, I_cm = m l²/12 = 1/12
      about the hinge axis, so I_pivot = 1/12 + 1·0.5² = 1/3 (a capsule geom
      would add end caps and a radius; the geom is visual only, mass-less);
    * hinge about +y, rod along +z at θ = 0, so positive θ tips towards +x and
      gravity gives +(m g l/2) sin θ, matching the sign of the built-in model;
    * integrator="Euler" is MuJoCo's semi-implicit Euler (velocity first, then
      position with the new velocity) — the same scheme as Gymnasium — with
      timestep = dt = 0.05 and frame skip 1. With no damping, armature or
      contacts the two are the same arithmetic up to rounding.
  Not modelled: the built-in clip |θ̇| ≤ 8 rad/s (MuJoCo has no velocity
  clip). While |θ̇| < 8 the trajectories agree to ~1e-12 per step.
  Observation (hetbo_obs): [θ, θ̇]; nominal state θ = π (hanging), reset
  spread U(±π) on θ and U(±1) on θ̇ as the built-in init_spread.
-->
<mujoco model="pendulum">
  <compiler angle="radian" autolimits="true"/>
  <option timestep="0.05" gravity="0 0 -10" integrator="Euler">
    <flag contact="disable"/>
  </option>
  <worldbody>
    <body name="pole">
      <joint name="theta" type="hinge" axis="0 1 0" damping="0" armature="0"/>
      <inertial pos="0 0 0.5" mass="1" diaginertia="0.08333333333333333 0.08333333333333333 1e-6"/>
      <geom type="capsule" fromto="0 0 0 0 0 1" size="0.02" mass="0" contype="0" conaffinity="0"/>
    </body>
  </worldbody>
  <actuator>
    <motor name="torque" joint="theta" gear="1" ctrlrange="-2 2"/>
  </actuator>
  <keyframe>
    <key name="home" qpos="3.141592653589793"/>
  </keyframe>
  <custom>
    <text name="hetbo_obs" data="qpos qvel"/>
    <numeric name="hetbo_frame_skip" data="1"/>
    <numeric name="hetbo_reset_spread" data="3.141592653589793 1"/>
  </custom>
</mujoco>
