<!--
  Unitree A1, authored for quad from the figures of shared/robots/a1.yaml (Unitree's published A1
  description as MuJoCo Menagerie distributes it). Primitive collision geometry only (capsule
  legs, box and cylinder trunk). Robot geoms collide with the floor but not with each other
  (contype 1 / conaffinity 0 on the robot, the reverse on the floor), as in go2.xml.
  Units: m, kg, s, rad, N m. The physics options are go2.xml's (the study sets the timestep).
-->
<mujoco model="a1">
  <compiler angle="radian" autolimits="true"/>
  <option timestep="0.0018" integrator="implicitfast" cone="elliptic" impratio="100" jacobian="sparse"/>

  <default>
    <joint damping="2.0" armature="0.01" frictionloss="0.2"/>
    <geom contype="1" conaffinity="0" friction="0.6" condim="1" margin="0.001" rgba="0.55 0.55 0.58 1"/>
    <motor ctrllimited="true" gear="1"/>
    <default class="hip">
      <joint axis="1 0 0" range="-0.802851 0.802851" damping="1.0"/>
      <motor ctrlrange="-33.5 33.5"/>
    </default>
    <default class="thigh">
      <joint axis="0 1 0" range="-1.0472 4.18879"/>
      <motor ctrlrange="-33.5 33.5"/>
    </default>
    <default class="calf">
      <joint axis="0 1 0" range="-2.69653 -0.916298"/>
      <motor ctrlrange="-33.5 33.5"/>
    </default>
    <default class="foot">
      <geom type="sphere" size="0.02" pos="0 0 -0.2" priority="1" condim="6"
            friction="0.8 0.02 0.01" solimp="0.015 1 0.031" rgba="0.15 0.15 0.15 1"/>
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
      <inertial pos="0 0.0041 -0.0005" mass="4.713" fullinertia="0.0158533 0.0377999 0.0456542 -3.66e-05 -6.11e-05 -2.75e-05"/>
      <geom type="box" size="0.125 0.04 0.057" pos="0 0 0"/>
      <geom type="cylinder" size="0.058 0.125" pos="0 -0.04 0" euler="0 1.5708 0"/>
      <geom type="cylinder" size="0.058 0.125" pos="0 0.04 0" euler="0 1.5708 0"/>
      <geom type="box" size="0.005 0.06 0.05" pos="0.25 0 0"/>

      <body name="FL_hip" pos="0.183 0.047 0">
        <inertial pos="-0.003311 0.000635 3.1e-05" quat="0.494499 0.491507 0.506268 0.507528" mass="0.696" diaginertia="0.000807752 0.00055293 0.000468983"/>
        <joint name="FL_hip_joint" class="hip"/>
        <geom type="cylinder" size="0.04 0.04" pos="0 0.055 0" euler="1.5708 0 0"/>
        <body name="FL_thigh" pos="0 0.08505 0">
          <inertial pos="-0.003237 -0.022327 -0.027326" quat="0.999125 0.00256393 -0.0409531 0.00806091" mass="1.013" diaginertia="0.00555739 0.00513936 0.00133944"/>
          <joint name="FL_thigh_joint" class="thigh"/>
          <geom type="capsule" size="0.015" fromto="-0.02 0 0 -0.02 0 -0.16"/>
          <geom type="capsule" size="0.015" fromto="0 0 0 -0.02 0 -0.1"/>
          <geom type="capsule" size="0.015" fromto="-0.02 0 -0.16 0 0 -0.2"/>
          <body name="FL_calf" pos="0 0 -0.2">
            <inertial pos="0.00472659 0 -0.131975" quat="0.706886 0.017653 0.017653 0.706886" mass="0.226" diaginertia="0.00340344 0.00339393 3.54834e-05"/>
            <joint name="FL_calf_joint" class="calf"/>
            <geom type="capsule" size="0.01" fromto="0 0 0 0.02 0 -0.13"/>
            <geom type="capsule" size="0.01" fromto="0.02 0 -0.13 0 0 -0.2"/>
            <geom name="FL" class="foot"/>
            <site name="FL_foot" pos="0 0 -0.2"/>
          </body>
        </body>
      </body>
      <body name="FR_hip" pos="0.183 -0.047 0">
        <inertial pos="-0.003311 -0.000635 3.1e-05" quat="0.507528 0.506268 0.491507 0.494499" mass="0.696" diaginertia="0.000807752 0.00055293 0.000468983"/>
        <joint name="FR_hip_joint" class="hip"/>
        <geom type="cylinder" size="0.04 0.04" pos="0 -0.055 0" euler="1.5708 0 0"/>
        <body name="FR_thigh" pos="0 -0.08505 0">
          <inertial pos="-0.003237 0.022327 -0.027326" quat="0.999125 -0.00256393 -0.0409531 -0.00806091" mass="1.013" diaginertia="0.00555739 0.00513936 0.00133944"/>
          <joint name="FR_thigh_joint" class="thigh"/>
          <geom type="capsule" size="0.015" fromto="-0.02 0 0 -0.02 0 -0.16"/>
          <geom type="capsule" size="0.015" fromto="0 0 0 -0.02 0 -0.1"/>
          <geom type="capsule" size="0.015" fromto="-0.02 0 -0.16 0 0 -0.2"/>
          <body name="FR_calf" pos="0 0 -0.2">
            <inertial pos="0.00472659 0 -0.131975" quat="0.706886 0.017653 0.017653 0.706886" mass="0.226" diaginertia="0.00340344 0.00339393 3.54834e-05"/>
            <joint name="FR_calf_joint" class="calf"/>
            <geom type="capsule" size="0.01" fromto="0 0 0 0.02 0 -0.13"/>
            <geom type="capsule" size="0.01" fromto="0.02 0 -0.13 0 0 -0.2"/>
            <geom name="FR" class="foot"/>
            <site name="FR_foot" pos="0 0 -0.2"/>
          </body>
        </body>
      </body>
      <body name="RL_hip" pos="-0.183 0.047 0">
        <inertial pos="0.003311 0.000635 3.1e-05" quat="0.506268 0.507528 0.494499 0.491507" mass="0.696" diaginertia="0.000807752 0.00055293 0.000468983"/>
        <joint name="RL_hip_joint" class="hip"/>
        <geom type="cylinder" size="0.04 0.04" pos="0 0.055 0" euler="1.5708 0 0"/>
        <body name="RL_thigh" pos="0 0.08505 0">
          <inertial pos="-0.003237 -0.022327 -0.027326" quat="0.999125 0.00256393 -0.0409531 0.00806091" mass="1.013" diaginertia="0.00555739 0.00513936 0.00133944"/>
          <joint name="RL_thigh_joint" class="thigh"/>
          <geom type="capsule" size="0.015" fromto="-0.02 0 0 -0.02 0 -0.16"/>
          <geom type="capsule" size="0.015" fromto="0 0 0 -0.02 0 -0.1"/>
          <geom type="capsule" size="0.015" fromto="-0.02 0 -0.16 0 0 -0.2"/>
          <body name="RL_calf" pos="0 0 -0.2">
            <inertial pos="0.00472659 0 -0.131975" quat="0.706886 0.017653 0.017653 0.706886" mass="0.226" diaginertia="0.00340344 0.00339393 3.54834e-05"/>
            <joint name="RL_calf_joint" class="calf"/>
            <geom type="capsule" size="0.01" fromto="0 0 0 0.02 0 -0.13"/>
            <geom type="capsule" size="0.01" fromto="0.02 0 -0.13 0 0 -0.2"/>
            <geom name="RL" class="foot"/>
            <site name="RL_foot" pos="0 0 -0.2"/>
          </body>
        </body>
      </body>
      <body name="RR_hip" pos="-0.183 -0.047 0">
        <inertial pos="0.003311 -0.000635 3.1e-05" quat="0.491507 0.494499 0.507528 0.506268" mass="0.696" diaginertia="0.000807752 0.00055293 0.000468983"/>
        <joint name="RR_hip_joint" class="hip"/>
        <geom type="cylinder" size="0.04 0.04" pos="0 -0.055 0" euler="1.5708 0 0"/>
        <body name="RR_thigh" pos="0 -0.08505 0">
          <inertial pos="-0.003237 0.022327 -0.027326" quat="0.999125 -0.00256393 -0.0409531 -0.00806091" mass="1.013" diaginertia="0.00555739 0.00513936 0.00133944"/>
          <joint name="RR_thigh_joint" class="thigh"/>
          <geom type="capsule" size="0.015" fromto="-0.02 0 0 -0.02 0 -0.16"/>
          <geom type="capsule" size="0.015" fromto="0 0 0 -0.02 0 -0.1"/>
          <geom type="capsule" size="0.015" fromto="-0.02 0 -0.16 0 0 -0.2"/>
          <body name="RR_calf" pos="0 0 -0.2">
            <inertial pos="0.00472659 0 -0.131975" quat="0.706886 0.017653 0.017653 0.706886" mass="0.226" diaginertia="0.00340344 0.00339393 3.54834e-05"/>
            <joint name="RR_calf_joint" class="calf"/>
            <geom type="capsule" size="0.01" fromto="0 0 0 0.02 0 -0.13"/>
            <geom type="capsule" size="0.01" fromto="0.02 0 -0.13 0 0 -0.2"/>
            <geom name="RR" class="foot"/>
            <site name="RR_foot" pos="0 0 -0.2"/>
          </body>
        </body>
      </body>
    </body>
  </worldbody>

  <actuator>
    <motor name="FL_hip" joint="FL_hip_joint" class="hip"/>
    <motor name="FL_thigh" joint="FL_thigh_joint" class="thigh"/>
    <motor name="FL_calf" joint="FL_calf_joint" class="calf"/>
    <motor name="FR_hip" joint="FR_hip_joint" class="hip"/>
    <motor name="FR_thigh" joint="FR_thigh_joint" class="thigh"/>
    <motor name="FR_calf" joint="FR_calf_joint" class="calf"/>
    <motor name="RL_hip" joint="RL_hip_joint" class="hip"/>
    <motor name="RL_thigh" joint="RL_thigh_joint" class="thigh"/>
    <motor name="RL_calf" joint="RL_calf_joint" class="calf"/>
    <motor name="RR_hip" joint="RR_hip_joint" class="hip"/>
    <motor name="RR_thigh" joint="RR_thigh_joint" class="thigh"/>
    <motor name="RR_calf" joint="RR_calf_joint" class="calf"/>
  </actuator>

  <keyframe>
    <key name="home" qpos="0 0 0.27 1 0 0 0  0 0.9 -1.8  0 0.9 -1.8  0 0.9 -1.8  0 0.9 -1.8"
         ctrl="0 0 0 0 0 0 0 0 0 0 0 0"/>
  </keyframe>
</mujoco>
