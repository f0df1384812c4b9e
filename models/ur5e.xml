<!--
  Universal Robots UR5e, written for pegrl from UR's published facts.

  Derivation:
  1. Body tree = the official standard DH table, one body per DH frame: body `link{i}` sits at
     DH frame i-1 and carries joint i (hinge about its local z). Its child sits at
     pos = (a_i, 0, d_i), rotated by Rx(alpha_i), so the MuJoCo joint angles equal the DH angles
     (same zero, same sign). DH: d1 0.1625, a2 -0.425, a3 -0.3922, d4 0.1333, d5 0.0997,
     d6 0.0996, alpha = (pi/2, 0, 0, pi/2, -pi/2, 0). Exact, not rounded.
  2. The `flange` body is DH frame 6 (tool flange); the `flange` site sits at its origin.
  3. Masses from UR's table (3.761, 8.058, 2.846, 1.37, 1.3, 0.365 kg); inertias are those of
     solid cylinders of the link's size (approximate, as UR publishes none).
  4. Servos as MuJoCo Menagerie's UR5e: position actuators kp 2000 / kv 400 (shoulder, elbow),
     kp 500 / kv 100 (wrists), torque limits 150 / 28 N m, armature 0.1. gravcomp="1" stands in
     for the controller's own gravity compensation.
  5. Collision geometry: capsules; robot geoms collide with the scene only (contype 1,
     conaffinity 0), never with each other.
-->
<mujoco model="ur5e">
  <compiler angle="radian" autolimits="true"/>
  <default>
    <default class="ur5e">
      <joint axis="0 0 1" armature="0.1" range="-6.283185307179586 6.283185307179586"/>
      <geom type="capsule" contype="1" conaffinity="0" rgba="0.7 0.7 0.75 1" group="1"/>
      <general gaintype="fixed" biastype="affine" ctrlrange="-6.283185307179586 6.283185307179586"
               gainprm="2000" biasprm="0 -2000 -400" forcerange="-150 150"/>
      <default class="ur5e_wrist">
        <general gainprm="500" biasprm="0 -500 -100" forcerange="-28 28"/>
      </default>
    </default>
  </default>

  <worldbody>
    <body name="base" childclass="ur5e">
      <inertial pos="0 0 0.03" mass="4.0" diaginertia="0.0044 0.0044 0.0072"/>
      <geom type="cylinder" size="0.075 0.04" pos="0 0 0.04"/>
      <body name="link1" gravcomp="1">
        <joint name="shoulder_pan"/>
        <inertial pos="0 0 0.09" mass="3.761" diaginertia="0.0102 0.0102 0.0067"/>
        <geom size="0.06 0.04" pos="0 0 0.1225"/>
        <body name="link2" pos="0 0 0.1625" euler="1.5707963267948966 0 0" gravcomp="1">
          <joint name="shoulder_lift"/>
          <inertial pos="-0.2125 0 0.138" mass="8.058" diaginertia="0.0151 0.1332 0.1332"/>
          <geom size="0.06" fromto="0 0 0.138 -0.425 0 0.138"/>
          <body name="link3" pos="-0.425 0 0" gravcomp="1">
            <joint name="elbow" range="-3.141592653589793 3.141592653589793"/>
            <inertial pos="-0.1961 0 0.007" mass="2.846" diaginertia="0.0036 0.0380 0.0380"/>
            <geom size="0.045" fromto="0 0 0.007 -0.3922 0 0.007"/>
            <body name="link4" pos="-0.3922 0 0" gravcomp="1">
              <joint name="wrist_1"/>
              <inertial pos="0 0 0.12" mass="1.37" diaginertia="0.0016 0.0016 0.0011"/>
              <geom size="0.04" fromto="0 0 0.09 0 0 0.1333"/>
              <body name="link5" pos="0 0 0.1333" euler="1.5707963267948966 0 0" gravcomp="1">
                <joint name="wrist_2"/>
                <inertial pos="0 0 0.09" mass="1.3" diaginertia="0.0016 0.0016 0.0010"/>
                <geom size="0.04" fromto="0 0 0.06 0 0 0.0997"/>
                <body name="link6" pos="0 0 0.0997" euler="-1.5707963267948966 0 0" gravcomp="1">
                  <joint name="wrist_3"/>
                  <inertial pos="0 0 0.08" mass="0.365" diaginertia="0.0002 0.0002 0.0002"/>
                  <geom type="cylinder" size="0.0375 0.035" pos="0 0 0.0646"/>
                  <body name="flange" pos="0 0 0.0996">
                    <site name="flange" size="0.005" rgba="1 0 0 1"/>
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
    <general class="ur5e" name="shoulder_pan" joint="shoulder_pan"/>
    <general class="ur5e" name="shoulder_lift" joint="shoulder_lift"/>
    <general class="ur5e" name="elbow" joint="elbow" ctrlrange="-3.141592653589793 3.141592653589793"/>
    <general class="ur5e_wrist" name="wrist_1" joint="wrist_1"/>
    <general class="ur5e_wrist" name="wrist_2" joint="wrist_2"/>
    <general class="ur5e_wrist" name="wrist_3" joint="wrist_3"/>
  </actuator>

  <keyframe>
    <key name="home" qpos="-1.5708 -1.5708 1.5708 -1.5708 -1.5708 0"
         ctrl="-1.5708 -1.5708 1.5708 -1.5708 -1.5708 0"/>
  </keyframe>
</mujoco>
