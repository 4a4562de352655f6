<!--
  hetbo skid-steer robot: a four-wheel-drive ground robot of the size of a
  small field robot (0.42 x 0.31 m chassis, 17 kg, wheel radius 0.098 m,
  wheelbase 0.262 m, track 0.37 m).

  The four wheels are driven by velocity servos, left pair and right pair
  commanded alike (scripts/sim/robot_sim.py maps a cmd_vel Twist to wheel
  speeds with the nominal track). The wheels touch the floor with Coulomb
  friction in all directions, so turning makes them skid sideways: the
  achieved yaw rate is below the commanded one (about 0.3-0.6 of it here,
  depending on speed and turn rate), which the kinematic unicycle model MPPI
  rolls out does not know.
  Motor torque limits make accelerations finite.
-->
<mujoco model="skid_steer">
  <compiler angle="radian" autolimits="true"/>
  <option timestep="0.002" integrator="implicitfast" gravity="0 0 -9.81"/>

  <default>
    <joint damping="0.05"/>
    <geom contype="1" conaffinity="1"/>
    <default class="wheel">
      <!-- a wheel touches the floor at one point (a sphere of the wheel's
           radius: one steady contact instead of a cylinder rim's chattering
           pair); condim 3 = isotropic sliding friction, so the wheels must
           skid sideways whenever the robot turns -->
      <geom type="sphere" size="0.098" mass="1.0"
            friction="0.8 0.005 0.0001" condim="3" rgba="0.1 0.1 0.1 1"/>
    </default>
    <default class="drive">
      <!-- velocity servo: torque = kv (target - speed), saturating at 10 N m -->
      <velocity kv="40" ctrlrange="-12 12" forcerange="-10 10"/>
    </default>
  </default>

  <worldbody>
    <light pos="0 0 4" dir="0 0 -1"/>
    <geom name="floor" type="plane" size="20 20 0.1" friction="0.8 0.005 0.0001" rgba="0.6 0.6 0.55 1"/>
    <!-- the circle the robot follows (radius 1 m), drawn only -->
    <site name="circle_ref" type="cylinder" size="1.0 0.0005" pos="0 0 0.0005" rgba="0.2 0.5 0.9 0.3"/>

    <body name="chassis" pos="0 0 0.14">
      <freejoint name="root"/>
      <geom name="hull" type="box" size="0.21 0.155 0.06" mass="13" rgba="0.9 0.7 0.1 1"/>
      <site name="imu" pos="0 0 0"/>
      <body name="wheel_fl" pos="0.131 0.185 -0.042">
        <joint name="fl" type="hinge" axis="0 1 0"/>
        <geom class="wheel"/>
      </body>
      <body name="wheel_rl" pos="-0.131 0.185 -0.042">
        <joint name="rl" type="hinge" axis="0 1 0"/>
        <geom class="wheel"/>
      </body>
      <body name="wheel_fr" pos="0.131 -0.185 -0.042">
        <joint name="fr" type="hinge" axis="0 1 0"/>
        <geom class="wheel"/>
      </body>
      <body name="wheel_rr" pos="-0.131 -0.185 -0.042">
        <joint name="rr" type="hinge" axis="0 1 0"/>
        <geom class="wheel"/>
      </body>
    </body>
  </worldbody>

  <contact>
    <exclude body1="chassis" body2="wheel_fl"/>
    <exclude body1="chassis" body2="wheel_rl"/>
    <exclude body1="chassis" body2="wheel_fr"/>
    <exclude body1="chassis" body2="wheel_rr"/>
  </contact>

  <actuator>
    <velocity name="fl" class="drive" joint="fl"/>
    <velocity name="rl" class="drive" joint="rl"/>
    <velocity name="fr" class="drive" joint="fr"/>
    <velocity name="rr" class="drive" joint="rr"/>
  </actuator>

  <sensor>
    <framepos name="pos" objtype="body" objname="chassis"/>
    <framequat name="quat" objtype="body" objname="chassis"/>
    <velocimeter name="body_vel" site="imu"/>
    <gyro name="body_gyro" site="imu"/>
  </sensor>
</mujoco>
