<!--
  Franka Emika Panda arm (no hand), written for pegrl from Franka's published facts.

  Derivation:
  1. Body tree = Franka's modified (Craig) DH table: T_i = Rx(alpha_{i-1}) Tx(a_{i-1}) Rz(q_i) Tz(d_i).
     Body `link{i}` is placed at pos = (a_{i-1}, -d_i sin(alpha_{i-1}), d_i cos(alpha_{i-1})),
     rotated by Rx(alpha_{i-1}), and carries joint i as a hinge about its local z, so MuJoCo's
     joint angles equal Franka's (same zero, same sign).
     a = (0, 0, 0, 0.0825, -0.0825, 0, 0.088), d = (0.333, 0, 0.316, 0, 0.384, 0, 0),
     alpha = (0, -pi/2, pi/2, pi/2, -pi/2, pi/2, pi/2); flange d = 0.107.
  2. The `flange` body is the flange frame; the `flange` site sits at its origin.
  3. Link masses 0.63 (link0), 4.97, 0.65, 3.23, 3.59, 1.23, 1.67, 0.74 kg; inertias approximate.
  4. Servos: position actuators kp 4500/4500/3500/3500/2000/2000/2000, kv = kp/10, torque
     limits 87 (joints 1-4) / 12 N m (5-7), armature 0.1, joint damping 1, joint limits as
     Franka's datasheet. gravcomp="1" stands in for the robot's own gravity compensation.
  5. Collision geometry: capsules; robot geoms collide with the scene only.
-->
<mujoco model="panda">
  <compiler angle="radian" autolimits="true"/>
  <default>
    <default class="panda">
      <joint axis="0 0 1" armature="0.1" damping="1"/>
      <geom type="capsule" contype="1" conaffinity="0" rgba="0.95 0.95 0.95 1" group="1"/>
      <general gaintype="fixed" biastype="affine"/>
    </default>
  </default>

  <worldbody>
    <body name="link0" childclass="panda">
      <inertial pos="-0.04 0 0.05" mass="0.63" diaginertia="0.003 0.003 0.003"/>
      <geom type="cylinder" size="0.07 0.07" pos="0 0 0.07"/>
      <body name="link1" pos="0 0 0.333" gravcomp="1">
        <joint name="joint1" range="-2.8973 2.8973"/>
        <inertial pos="0 -0.03 -0.07" mass="4.97" diaginertia="0.70 0.70 0.009"/>
        <geom size="0.06" fromto="0 0 -0.19 0 0 -0.05"/>
        <body name="link2" euler="-1.5707963267948966 0 0" gravcomp="1">
          <joint name="joint2" range="-1.7628 1.7628"/>
          <inertial pos="0 -0.07 0.03" mass="0.65" diaginertia="0.008 0.003 0.008"/>
          <geom size="0.06" fromto="0 0 -0.06 0 0 0.06"/>
          <body name="link3" pos="0 -0.316 0" euler="1.5707963267948966 0 0" gravcomp="1">
            <joint name="joint3" range="-2.8973 2.8973"/>
            <inertial pos="0.04 0.03 -0.07" mass="3.23" diaginertia="0.037 0.036 0.011"/>
            <geom size="0.06" fromto="0 0 -0.15 0 0 -0.06"/>
            <body name="link4" pos="0.0825 0 0" euler="1.5707963267948966 0 0" gravcomp="1">
              <joint name="joint4" range="-3.0718 -0.0698"/>
              <inertial pos="-0.05 0.1 0.03" mass="3.59" diaginertia="0.026 0.020 0.020"/>
              <geom size="0.06" fromto="0 0 -0.06 0 0 0.06"/>
              <body name="link5" pos="-0.0825 0.384 0" euler="-1.5707963267948966 0 0" gravcomp="1">
                <joint name="joint5" range="-2.8973 2.8973"/>
                <inertial pos="0 0.04 -0.11" mass="1.23" diaginertia="0.036 0.028 0.009"/>
                <geom size="0.05" fromto="0 0 -0.26 0 0 -0.09"/>
                <body name="link6" euler="1.5707963267948966 0 0" gravcomp="1">
                  <joint name="joint6" range="-0.0175 3.7525"/>
                  <inertial pos="0.06 -0.01 0.01" mass="1.67" diaginertia="0.002 0.004 0.005"/>
                  <geom size="0.05" fromto="0 0 -0.04 0 0 0.04"/>
                  <body name="link7" pos="0.088 0 0" euler="1.5707963267948966 0 0" gravcomp="1">
                    <joint name="joint7" range="-2.8973 2.8973"/>
                    <inertial pos="0 0 0.08" mass="0.74" diaginertia="0.0013 0.0013 0.0010"/>
                    <geom type="cylinder" size="0.045 0.03" pos="0 0 0.065"/>
                    <body name="flange" pos="0 0 0.107">
                      <site name="flange" size="0.005" rgba="1 0 0 1"/>
                    </body>
                  </body>
                </body>
              </body>
            </body>
          </body>
        </body>
      </body>
    </body>
  </worldbody>

  <actuator>
    <general class="panda" name="joint1" joint="joint1" gainprm="4500" biasprm="0 -4500 -450" forcerange="-87 87" ctrlrange="-2.8973 2.8973"/>
    <general class="panda" name="joint2" joint="joint2" gainprm="4500" biasprm="0 -4500 -450" forcerange="-87 87" ctrlrange="-1.7628 1.7628"/>
    <general class="panda" name="joint3" joint="joint3" gainprm="3500" biasprm="0 -3500 -350" forcerange="-87 87" ctrlrange="-2.8973 2.8973"/>
    <general class="panda" name="joint4" joint="joint4" gainprm="3500" biasprm="0 -3500 -350" forcerange="-87 87" ctrlrange="-3.0718 -0.0698"/>
    <general class="panda" name="joint5" joint="joint5" gainprm="2000" biasprm="0 -2000 -200" forcerange="-12 12" ctrlrange="-2.8973 2.8973"/>
    <general class="panda" name="joint6" joint="joint6" gainprm="2000" biasprm="0 -2000 -200" forcerange="-12 12" ctrlrange="-0.0175 3.7525"/>
    <general class="panda" name="joint7" joint="joint7" gainprm="2000" biasprm="0 -2000 -200" forcerange="-12 12" ctrlrange="-2.8973 2.8973"/>
  </actuator>

  <keyframe>
    <key name="home" qpos="0 0 0 -1.57079 0 1.57079 -0.7853"
         ctrl="0 0 0 -1.57079 0 1.57079 -0.7853"/>
  </keyframe>
</mujoco>
