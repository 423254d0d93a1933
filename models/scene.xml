<mujoco model="wmr_ball_ideal">
  <compiler angle="radian"/>
  <option timestep="0.001" impratio="10" integrator="implicitfast" cone="elliptic" noslip_iterations="0"/>
  <visual>
    <global offwidth="1280" offheight="720"/>
  </visual>
  <default>
    <default class="/">
      <geom contype="0" conaffinity="1" solref="0.002 1" solimp="0.90000000000000002 0.94999999999999996 0.001"/>
      <default class="visual">
        <geom contype="0" conaffinity="0" group="1" mass="0"/>
      </default>
    </default>
  </default>
  <asset>
    <material name="chassis" class="/" rgba="0.20000000000000001 0.40000000000000002 0.80000000000000004 1"/>
    <material name="wheel" class="/" rgba="0.14999999999999999 0.14999999999999999 0.14999999999999999 1"/>
    <material name="caster" class="/" rgba="0.69999999999999996 0.69999999999999996 0.69999999999999996 1"/>
    <texture name="grid" class="/" type="2d" builtin="checker" rgb1="0.84999999999999998 0.84999999999999998 0.84999999999999998" rgb2="0.69999999999999996 0.69999999999999996 0.69999999999999996" width="512" height="512"/>
    <material name="grid" class="/" texture="grid" texrepeat="1 1" texuniform="true"/>
  </asset>
  <worldbody>
    <light name="sun" class="/" directional="true" pos="0 0 10" dir="0 0 -1"/>
    <geom name="floor" class="/" type="plane" contype="1" conaffinity="1" condim="3" priority="1" size="0 0 0.050000000000000003" material="grid" friction="1 0 0"/>
    <body name="chassis" pos="0 0 0.14999999999999999">
      <freejoint name="root"/>
      <site name="P0" class="/" pos="0 0 0" size="0.02" rgba="1 0 0 1"/>
      <site name="Pc" class="/" pos="0.29999999999999999 0 0" size="0.02" rgba="0 1 0 1"/>
      <geom name="chassis_visual" class="visual" type="box" size="0.75 0.60000000000000009 0.037499999999999999" material="chassis" pos="0 0 0"/>
      <body name="caster_front_ball" pos="0.75 0 -0.10000000000000001">
        <joint name="caster_front_suspension" class="/" type="slide" axis="0 0 1" stiffness="15696" springref="-0.0074375000000000014" damping="1011.2772122420241"/>
        <inertial pos="0 0 0" mass="0.10000000000000001" diaginertia="0.0001 0.0001 0.0001"/>
        <geom name="caster_front" class="/" type="sphere" condim="1" priority="2" size="0.049999999999999996" material="caster"/>
      </body>
      <body name="caster_rear_ball" pos="-0.75 0 -0.10000000000000001">
        <joint name="caster_rear_suspension" class="/" type="slide" axis="0 0 1" stiffness="15696" springref="6.2500000000000001e-05" damping="1011.2772122420241"/>
        <inertial pos="0 0 0" mass="0.10000000000000001" diaginertia="0.0001 0.0001 0.0001"/>
        <geom name="caster_rear" class="/" type="sphere" condim="1" priority="2" size="0.049999999999999996" material="caster"/>
      </body>
      <inertial pos="0.30201342281879195 0 0.00067114093959731551" mass="29.800000000000001" diaginertia="15.625 15.625 15.494179194630874"/>
      <body name="wheel_right" pos="0 -0.75 0">
        <joint name="wheel_right" class="/" type="hinge" axis="0 1 0"/>
        <inertial pos="0 0 0" mass="1" diaginertia="0.0025000000000000001 0.0050000000000000001 0.0025000000000000001"/>
        <geom name="wheel_right_visual" class="visual" type="cylinder" size="0.14999999999999999 0.02" material="wheel" zaxis="0 1 0"/>
        <geom name="wheel_right_collision" class="/" type="sphere" condim="3" group="3" size="0.14999999999999999" friction="1 0 0" rgba="0 0 0 0"/>
      </body>
      <body name="wheel_left" pos="0 0.75 0">
        <joint name="wheel_left" class="/" type="hinge" axis="0 1 0"/>
        <inertial pos="0 0 0" mass="1" diaginertia="0.0025000000000000001 0.0050000000000000001 0.0025000000000000001"/>
        <geom name="wheel_left_visual" class="visual" type="cylinder" size="0.14999999999999999 0.02" material="wheel" zaxis="0 1 0"/>
        <geom name="wheel_left_collision" class="/" type="sphere" condim="3" group="3" size="0.14999999999999999" friction="1 0 0" rgba="0 0 0 0"/>
      </body>
    </body>
  </worldbody>
  <actuator>
    <motor name="motor_right" class="/" ctrllimited="false" gear="1" joint="wheel_right"/>
    <motor name="motor_left" class="/" ctrllimited="false" gear="1" joint="wheel_left"/>
  </actuator>
</mujoco>
