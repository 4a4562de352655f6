<!--
  hetbo acrobot: the MuJoCo twin of hetbo-mppi's built-in Acrobot
  (rust/mppi/src/models.rs, = Gymnasium Acrobot-v1 "book" dynamics with a
  continuous elbow torque).

  Built-in model: l1 = l2 = 1 m, m1 = m2 = 1 kg, COM at lc1 = lc2 = 0.5 m,
  I1 = I2 = 1 kg·m² about each link's COM (Spong's form: d1 = m1 lc1² +
  m2(l1² + lc2² + 2 l1 lc2 cos θ2) + I1 + I2), g = 9.8, θ1 = 0 hanging down,
  θ2 relative to link 1, |τ| ≤ 1 N·m on the elbow, one classical RK4 step of
  dt = 0.2 s per action. The book dynamics are the exact Lagrangian of this
  double pendulum, so here:
    * link 1: hinge about +y at the origin, 1 kg at 0.5 m along −z,
      I_cm = 1 about y; link 2: hinge about +y at 1 m along −z, same inertia;
    * integrator="RK4", timestep = 0.2, frame skip 1: MuJoCo's RK4 is the
      classical four-stage scheme with the control held, the same as the
      built-in step, so the two agree to rounding.
  Not modelled: the built-in wrap of θ1, θ2 into [−π, π) (compare wrapped
  angles; the dynamics only see sin/cos) and its speed clips |θ̇1| ≤ 4π,
  |θ̇2| ≤ 9π.
  Observation (hetbo_obs): [θ1, θ2, θ̇1, θ̇2] (angles not wrapped); nominal
  state zero, reset spread U(±0.1) on all four as the built-in init_spread.
-->
<mujoco model="acrobot">
  <compiler angle="radian" autolimits="true"/>
  <option timestep="0.2" gravity="0 0 -9.8" integrator="RK4">
    <flag contact="disable"/>
  </option>
  <worldbody>
    <body name="link1">
      <joint name="theta1" type="hinge" axis="0 1 0" damping="0" armature="0"/>
      <inertial pos="0 0 -0.5" mass="1" diaginertia="1 1 1"/>
      <geom type="capsule" fromto="0 0 0 0 0 -1" size="0.03" mass="0" contype="0" conaffinity="0"/>
      <body name="link2" pos="0 0 -1">
        <joint name="theta2" type="hinge" axis="0 1 0" damping="0" armature="0"/>
        <inertial pos="0 0 -0.5" mass="1" diaginertia="1 1 1"/>
        <geom type="capsule" fromto="0 0 0 0 0 -1" size="0.03" mass="0" contype="0" conaffinity="0"/>
      </body>
    </body>
  </worldbody>
  <actuator>
    <motor name="elbow_torque" joint="theta2" gear="1" ctrlrange="-1 1"/>
  </actuator>
  <custom>
    <text name="hetbo_obs" data="qpos qvel"/>
    <numeric name="hetbo_frame_skip" data="1"/>
    <numeric name="hetbo_reset_spread" data="0.1 0.1 0.1 0.1"/>
  </custom>
</mujoco>
