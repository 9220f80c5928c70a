<!--
  Unitree Go2, authored for quad from the figures of shared/robots/go2.yaml
  (Unitree's published Go2 description, BSD-3-Clause). Primitive collision
  geometry only. Robot geoms collide with the floor but not with each other
  (contype 1 / conaffinity 0 on the robot, the reverse on the floor).
  Units: m, kg, s, rad, N m.
  jacobian="sparse": the same constraint solver on sparse matrices; for this
  18-dof model with 2-4 elliptic foot contacts it is ~25 % faster than the
  dense default (bench/bench_physics.py), and the trajectories agree to rounding.
-->
<mujoco model="go2">
  <compiler angle="radian" autolimits="true"/>
  <option timestep="0.0018" integrator="implicitfast" cone="elliptic" impratio="100" jacobian="sparse"/>

  <default>
    <joint damping="2.0" armature="0.01" frictionloss="0.2"/>
    <geom contype="1" conaffinity="0" friction="0.6" condim="1" margin="0.001" rgba="0.75 0.75 0.78 1"/>
    <motor ctrllimited="true" gear="1"/>
    <default class="hip">
      <joint axis="1 0 0" range="-1.0472 1.0472"/>
      <motor ctrlrange="-23.7 23.7"/>
    </default>
    <default class="thigh_front">
      <joint axis="0 1 0" range="-1.5708 3.4907"/>
      <motor ctrlrange="-23.7 23.7"/>
    </default>
    <default class="thigh_rear">
      <joint axis="0 1 0" range="-0.5236 4.5379"/>
      <motor ctrlrange="-23.7 23.7"/>
    </default>
    <default class="calf">
      <joint axis="0 1 0" range="-2.7227 -0.83776"/>
      <motor ctrlrange="-45.43 45.43"/>
    </default>
    <default class="foot">
      <geom type="sphere" size="0.022" pos="-0.002 0 -0.213" priority="1" condim="6"
            friction="0.8 0.02 0.01" solimp="0.015 1 0.022" rgba="0.15 0.15 0.15 1"/>
    </default>
  </default>

  <visual>
    <headlight ambient="0.4 0.4 0.4" diffuse="0.6 0.6 0.6"/>
  </visual>

  <asset>
    <texture name="grid" type="2d" builtin="checker" rgb1="0.25 0.28 0.32" rgb2="0.35 0.38 0.42" width="512" height="512"/>
    <material name="grid" texture="grid" texrepeat="8 8" reflectance="0.1"/>
  </asset>

  <worldbody>
    <light pos="0 0 3" dir="0 0 -1" directional="true"/>
    <geom name="floor" type="plane" size="0 0 0.05" material="grid" contype="0" conaffinity="1" condim="3" friction="1 0.005 0.0001"/>

    <body name="base" pos="0 0 0.29">
      <freejoint name="root"/>
      <inertial pos="0.021112 0 -0.005366" quat="-0.000543471 0.713435 -0.00173769 0.700719"
                mass="6.921" diaginertia="0.107027 0.0980771 0.0244531"/>
      <geom name="trunk" type="box" size="0.1881 0.04675 0.057"/>
      <geom name="head_upper" type="cylinder" size="0.05 0.045" pos="0.285 0 0.01" euler="1.5708 0 0"/>
      <geom name="head_lower" type="sphere" size="0.047" pos="0.293 0 -0.06"/>
      <site name="imu" pos="-0.02557 0 0.04232"/>

      <body name="FL_hip" pos="0.1934 0.0465 0">
        <inertial pos="-0.0054 0.00194 -0.000105" mass="0.678" diaginertia="0.00088403 0.000596003 0.000479967"/>
        <joint name="FL_hip_joint" class="hip"/>
        <geom type="cylinder" size="0.046 0.02" pos="0 0.08 0" euler="1.5708 0 0"/>
        <body name="FL_thigh" pos="0 0.0955 0">
          <inertial pos="-0.00374 -0.0223 -0.0327" mass="1.152" diaginertia="0.00594973 0.00584149 0.000878787"/>
          <joint name="FL_thigh_joint" class="thigh_front"/>
          <geom type="box" size="0.1065 0.01225 0.017" pos="0 0 -0.1065" euler="0 1.5708 0"/>
          <body name="FL_calf" pos="0 0 -0.213">
            <inertial pos="0.00629595 -0.000622121 -0.141417" mass="0.241352" diaginertia="0.0014901 0.00146356 5.31397e-05"/>
            <joint name="FL_calf_joint" class="calf"/>
            <geom type="cylinder" size="0.012 0.06" pos="0.008 0 -0.06" euler="0 -0.21 0"/>
            <geom type="cylinder" size="0.011 0.0325" pos="0.02 0 -0.148" euler="0 0.05 0"/>
            <geom name="FL" class="foot"/>
            <site name="FL_foot" pos="-0.002 0 -0.213"/>
          </body>
        </body>
      </body>

      <body name="FR_hip" pos="0.1934 -0.0465 0">
        <inertial pos="-0.0054 -0.00194 -0.000105" mass="0.678" diaginertia="0.00088403 0.000596003 0.000479967"/>
        <joint name="FR_hip_joint" class="hip"/>
        <geom type="cylinder" size="0.046 0.02" pos="0 -0.08 0" euler="1.5708 0 0"/>
        <body name="FR_thigh" pos="0 -0.0955 0">
          <inertial pos="-0.00374 0.0223 -0.0327" mass="1.152" diaginertia="0.00594973 0.00584149 0.000878787"/>
          <joint name="FR_thigh_joint" class="thigh_front"/>
          <geom type="box" size="0.1065 0.01225 0.017" pos="0 0 -0.1065" euler="0 1.5708 0"/>
          <body name="FR_calf" pos="0 0 -0.213">
            <inertial pos="0.00629595 0.000622121 -0.141417" mass="0.241352" diaginertia="0.0014901 0.00146356 5.31397e-05"/>
            <joint name="FR_calf_joint" class="calf"/>
            <geom type="cylinder" size="0.012 0.06" pos="0.008 0 -0.06" euler="0 -0.21 0"/>
            <geom type="cylinder" size="0.011 0.0325" pos="0.02 0 -0.148" euler="0 0.05 0"/>
            <geom name="FR" class="foot"/>
            <site name="FR_foot" pos="-0.002 0 -0.213"/>
          </body>
        </body>
      </body>

      <body name="RL_hip" pos="-0.1934 0.0465 0">
        <inertial pos="0.0054 0.00194 -0.000105" mass="0.678" diaginertia="0.00088403 0.000596003 0.000479967"/>
        <joint name="RL_hip_joint" class="hip"/>
        <geom type="cylinder" size="0.046 0.02" pos="0 0.08 0" euler="1.5708 0 0"/>
        <body name="RL_thigh" pos="0 0.0955 0">
          <inertial pos="-0.00374 -0.0223 -0.0327" mass="1.152" diaginertia="0.00594973 0.00584149 0.000878787"/>
          <joint name="RL_thigh_joint" class="thigh_rear"/>
          <geom type="box" size="0.1065 0.01225 0.017" pos="0 0 -0.1065" euler="0 1.5708 0"/>
          <body name="RL_calf" pos="0 0 -0.213">
            <inertial pos="0.00629595 -0.000622121 -0.141417" mass="0.241352" diaginertia="0.0014901 0.00146356 5.31397e-05"/>
            <joint name="RL_calf_joint" class="calf"/>
            <geom type="cylinder" size="0.012 0.06" pos="0.008 0 -0.06" euler="0 -0.21 0"/>
            <geom type="cylinder" size="0.011 0.0325" pos="0.02 0 -0.148" euler="0 0.05 0"/>
            <geom name="RL" class="foot"/>
            <site name="RL_foot" pos="-0.002 0 -0.213"/>
          </body>
        </body>
      </body>

      <body name="RR_hip" pos="-0.1934 -0.0465 0">
        <inertial pos="0.0054 -0.00194 -0.000105" mass="0.678" diaginertia="0.00088403 0.000596003 0.000479967"/>
        <joint name="RR_hip_joint" class="hip"/>
        <geom type="cylinder" size="0.046 0.02" pos="0 -0.08 0" euler="1.5708 0 0"/>
        <body name="RR_thigh" pos="0 -0.0955 0">
          <inertial pos="-0.00374 0.0223 -0.0327" mass="1.152" diaginertia="0.00594973 0.00584149 0.000878787"/>
          <joint name="RR_thigh_joint" class="thigh_rear"/>
          <geom type="box" size="0.1065 0.01225 0.017" pos="0 0 -0.1065" euler="0 1.5708 0"/>
          <body name="RR_calf" pos="0 0 -0.213">
            <inertial pos="0.00629595 0.000622121 -0.141417" mass="0.241352" diaginertia="0.0014901 0.00146356 5.31397e-05"/>
            <joint name="RR_calf_joint" class="calf"/>
            <geom type="cylinder" size="0.012 0.06" pos="0.008 0 -0.06" euler="0 -0.21 0"/>
            <geom type="cylinder" size="0.011 0.0325" pos="0.02 0 -0.148" euler="0 0.05 0"/>
            <geom name="RR" class="foot"/>
            <site name="RR_foot" pos="-0.002 0 -0.213"/>
          </body>
        </body>
      </body>
    </body>
  </worldbody>

  <actuator>
    <motor name="FL_hip" joint="FL_hip_joint" class="hip"/>
    <motor name="FL_thigh" joint="FL_thigh_joint" class="thigh_front"/>
    <motor name="FL_calf" joint="FL_calf_joint" class="calf"/>
    <motor name="FR_hip" joint="FR_hip_joint" class="hip"/>
    <motor name="FR_thigh" joint="FR_thigh_joint" class="thigh_front"/>
    <motor name="FR_calf" joint="FR_calf_joint" class="calf"/>
    <motor name="RL_hip" joint="RL_hip_joint" class="hip"/>
    <motor name="RL_thigh" joint="RL_thigh_joint" class="thigh_rear"/>
    <motor name="RL_calf" joint="RL_calf_joint" class="calf"/>
    <motor name="RR_hip" joint="RR_hip_joint" class="hip"/>
    <motor name="RR_thigh" joint="RR_thigh_joint" class="thigh_rear"/>
    <motor name="RR_calf" joint="RR_calf_joint" class="calf"/>
  </actuator>

  <keyframe>
    <key name="home" qpos="0 0 0.27 1 0 0 0  0 0.9 -1.8  0 0.9 -1.8  0 0.9 -1.8  0 0.9 -1.8"
         ctrl="0 0 0 0 0 0 0 0 0 0 0 0"/>
  </keyframe>
</mujoco>
