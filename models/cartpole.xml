<!--
  hetbo cart-pole: the MuJoCo twin of hetbo-mppi's built-in CartPole
  (rust/mppi/src/models.rs, = Gymnasium CartPole-v1 with a continuous force).

  Built-in model: g = 9.8, cart 1.0 kg, pole 0.1 kg, half-length l = 0.5 m,
  |F| ≤ 10 N, τ = 0.02 s. Its equations (Florian 2007, frictionless) are the
  exact Lagrangian of a cart on a rail carrying a uniform rod of length 2l
  hinged at one end: I_cm = m_p (2l)²/12 = m_p l²/3 (the 4/3 in
  θ̈ = (g sin θ − cos θ·tmp)/(l(4/3 − m_p cos²θ/(m_c+m_p)))). Here:
    * cart: slide joint along x, 1.0 kg; pole: hinge about +y at the cart,
      0.1 kg at 0.5 m along +z, I_cm = 0.1·0.5²/3 = 0.008333 about y;
      positive θ tips the pole towards +x and +F pushes the cart to +x, as
      in Gymnasium (θ̈ has −cos θ·F);
    * the continuous dynamics are therefore identical; the integrators are
      not: Gymnasium/hetbo use explicit Euler (position with the old
      velocity), MuJoCo offers semi-implicit Euler, RK4 and implicit. Both
      Euler variants are first order and differ by O(τ²) per step, O(τ) over
      an episode. integrator="Euler" with timestep = τ = 0.02 s, frame skip 1
      keeps the per-step arithmetic closest (same τ, same first-order
      accuracy); tests/python/test_models.py measures the gap against the
      built-in model through its FMU and states the tolerance.
  Observation (hetbo_obs): [x, ẋ, θ, θ̇]; nominal state all zero, reset
  spread U(±0.05) on all four as the built-in init_spread.
-->
<mujoco model="cartpole">
  <compiler angle="radian" autolimits="true"/>
  <option timestep="0.02" gravity="0 0 -9.8" integrator="Euler">
    <flag contact="disable"/>
  </option>
  <worldbody>
    <body name="cart">
      <joint name="x" type="slide" axis="1 0 0" damping="0" armature="0"/>
      <inertial pos="0 0 0" mass="1.0" diaginertia="0.001 0.001 0.001"/>
      <geom type="box" size="0.2 0.1 0.05" mass="0" contype="0" conaffinity="0"/>
      <body name="pole">
        <joint name="theta" type="hinge" axis="0 1 0" damping="0" armature="0"/>
        <inertial pos="0 0 0.5" mass="0.1" diaginertia="0.008333333333333333 0.008333333333333333 1e-7"/>
        <geom type="capsule" fromto="0 0 0 0 0 1" size="0.02" mass="0" contype="0" conaffinity="0"/>
      </body>
    </body>
  </worldbody>
  <actuator>
    <motor name="force" joint="x" gear="1" ctrlrange="-10 10"/>
  </actuator>
  <custom>
    <text name="hetbo_obs" data="qpos[0] qvel[0] qpos[1] qvel[1]"/>
    <numeric name="hetbo_frame_skip" data="1"/>
    <numeric name="hetbo_reset_spread" data="0.05 0.05 0.05 0.05"/>
  </custom>
</mujoco>
