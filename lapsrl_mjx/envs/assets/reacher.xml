<!--
  Two-link planar reacher with the physics of Gymnasium's Reacher-v5 (reacher.xml, frame_skip 2).

  Written for lapsrl_mjx from the model's facts; the dynamics match Gymnasium's file:
    * RK4, timestep 0.01 s (the env steps twice per action, dt = 0.02 s); gravity along -z, which
      exerts no torque on the z-axis hinges and no force along the x/y target slides.
    * arm joints: armature 1, damping 1; joint0 unlimited, joint1 limited to [-3, 3] rad.
    * links: capsules of radius 0.01 from 0 to 0.1 m; the fingertip body 0.11 m beyond joint1
      (sphere of radius 0.01); masses come from the geoms (inertiafromgeom, density 1000).
    * target: a sphere of radius 0.009 on two slide joints (x, y), range [-0.27, 0.27] and
      limited as in Gymnasium, armature/damping/stiffness 0; ref = body offset, so qpos of the
      slides is the target's world position.
    * motors: gear 200 on each arm joint, ctrlrange [-1, 1].
    * no contacts: every geom has contype = conaffinity = 0.
  Only the purely visual worldbody geoms of Gymnasium's arena (walls) are left out; world geoms
  carry no mass into the dynamics.
-->
<mujoco model="lapsrl_reacher">
  <compiler angle="radian" inertiafromgeom="true"/>
  <option timestep="0.01" integrator="RK4" gravity="0 0 -9.81"/>

  <default>
    <joint limited="true" armature="1" damping="1"/>
    <geom contype="0" conaffinity="0" rgba="0.2 0.5 0.7 1"/>
  </default>

  <worldbody>
    <geom name="ground" type="plane" size="1 1 10" pos="0 0 0" rgba="0.9 0.9 0.9 1"/>
    <geom name="root" type="cylinder" fromto="0 0 0 0 0 0.02" size="0.011" rgba="0.8 0.4 0.6 1"/>

    <body name="body0" pos="0 0 0.01">
      <joint name="joint0" type="hinge" axis="0 0 1" pos="0 0 0" limited="false"/>
      <geom name="link0" type="capsule" fromto="0 0 0 0.1 0 0" size="0.01"/>
      <body name="body1" pos="0.1 0 0">
        <joint name="joint1" type="hinge" axis="0 0 1" pos="0 0 0" range="-3.0 3.0"/>
        <geom name="link1" type="capsule" fromto="0 0 0 0.1 0 0" size="0.01"/>
        <body name="fingertip" pos="0.11 0 0">
          <geom name="fingertip" type="sphere" pos="0 0 0" size="0.01" rgba="0.1 0.8 0.6 1"/>
        </body>
      </body>
    </body>

    <body name="target" pos="0.1 -0.1 0.01">
      <joint name="target_x" type="slide" axis="1 0 0" pos="0 0 0" range="-0.27 0.27" ref="0.1"
             armature="0" damping="0" stiffness="0"/>
      <joint name="target_y" type="slide" axis="0 1 0" pos="0 0 0" range="-0.27 0.27" ref="-0.1"
             armature="0" damping="0" stiffness="0"/>
      <geom name="target" type="sphere" pos="0 0 0" size="0.009" rgba="0.9 0.2 0.2 1"/>
    </body>
  </worldbody>

  <actuator>
    <motor name="motor0" joint="joint0" gear="200" ctrllimited="true" ctrlrange="-1 1"/>
    <motor name="motor1" joint="joint1" gear="200" ctrllimited="true" ctrlrange="-1 1"/>
  </actuator>
</mujoco>
