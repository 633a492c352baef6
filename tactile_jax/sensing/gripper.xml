<!-- SeeGrip-like three-finger tactile gripper (tactile-jax).
     Frames: the model's world frame is the wrist (EEF) frame. Its z axis is the approach direction
     (out of the palm); the middle finger stands at +x, the two others opposite at 150 and 210 deg.
     Each finger has a proximal and a distal hinge (closing is positive) and a tactile pad on each
     link: a site whose frame is the pad frame (x along the link, z the pad normal pointing into
     the grasp, origin on the pad's base at its centre). Pad base 6 x 3 cm; foam 4 mm (in code).
     The arm is abstracted away: the wrist pose T_world_eef is an input of the simulation. -->
<mujoco model="seegrip_like">
  <compiler angle="degree" autolimits="true"/>
  <option gravity="0 0 0"/>
  <!-- contacts are computed in JAX against the true object geometry, not by MuJoCo -->
  <default>
    <geom contype="0" conaffinity="0"/>
  </default>
  <asset>
    <material name="palm" rgba="0.35 0.35 0.4 1"/>
    <material name="link" rgba="0.55 0.55 0.6 1"/>
    <material name="pad" rgba="0.9 0.6 0.2 1"/>
  </asset>
  <worldbody>
    <body name="palm">
      <geom name="palm" type="cylinder" size="0.055 0.015" pos="0 0 0.015" material="palm" mass="0.6"/>
      <body name="middle_base" pos="0.040000 0.000000 0.03" quat="1.000000 0 0 0.000000">
        <body name="middle_proximal">
          <joint name="middle_proximal" type="hinge" axis="0 -1 0" range="-20 95" armature="0.001" damping="0.1"/>
          <geom name="middle_proximal_link" type="box" size="0.006 0.017 0.035" pos="0.002 0 0.035" material="link" mass="0.08"/>
          <site name="middle_proximal_pad" type="box" size="0.030 0.015 0.002" pos="-0.006 0 0.035" quat="0.707107 0 -0.707107 0" material="pad"/>
          <body name="middle_distal" pos="0 0 0.070">
            <joint name="middle_distal" type="hinge" axis="0 -1 0" range="0 100" armature="0.001" damping="0.1"/>
            <geom name="middle_distal_link" type="box" size="0.006 0.017 0.035" pos="0.002 0 0.035" material="link" mass="0.06"/>
            <site name="middle_distal_pad" type="box" size="0.030 0.015 0.002" pos="-0.006 0 0.035" quat="0.707107 0 -0.707107 0" material="pad"/>
          </body>
        </body>
      </body>
      <body name="left_base" pos="-0.034641 0.020000 0.03" quat="0.258819 0 0 0.965926">
        <body name="left_proximal">
          <joint name="left_proximal" type="hinge" axis="0 -1 0" range="-20 95" armature="0.001" damping="0.1"/>
          <geom name="left_proximal_link" type="box" size="0.006 0.017 0.035" pos="0.002 0 0.035" material="link" mass="0.08"/>
          <site name="left_proximal_pad" type="box" size="0.030 0.015 0.002" pos="-0.006 0 0.035" quat="0.707107 0 -0.707107 0" material="pad"/>
          <body name="left_distal" pos="0 0 0.070">
            <joint name="left_distal" type="hinge" axis="0 -1 0" range="0 100" armature="0.001" damping="0.1"/>
            <geom name="left_distal_link" type="box" size="0.006 0.017 0.035" pos="0.002 0 0.035" material="link" mass="0.06"/>
            <site name="left_distal_pad" type="box" size="0.030 0.015 0.002" pos="-0.006 0 0.035" quat="0.707107 0 -0.707107 0" material="pad"/>
          </body>
        </body>
      </body>
      <body name="right_base" pos="-0.034641 -0.020000 0.03" quat="-0.258819 0 0 0.965926">
        <body name="right_proximal">
          <joint name="right_proximal" type="hinge" axis="0 -1 0" range="-20 95" armature="0.001" damping="0.1"/>
          <geom name="right_proximal_link" type="box" size="0.006 0.017 0.035" pos="0.002 0 0.035" material="link" mass="0.08"/>
          <site name="right_proximal_pad" type="box" size="0.030 0.015 0.002" pos="-0.006 0 0.035" quat="0.707107 0 -0.707107 0" material="pad"/>
          <body name="right_distal" pos="0 0 0.070">
            <joint name="right_distal" type="hinge" axis="0 -1 0" range="0 100" armature="0.001" damping="0.1"/>
            <geom name="right_distal_link" type="box" size="0.006 0.017 0.035" pos="0.002 0 0.035" material="link" mass="0.06"/>
            <site name="right_distal_pad" type="box" size="0.030 0.015 0.002" pos="-0.006 0 0.035" quat="0.707107 0 -0.707107 0" material="pad"/>
          </body>
        </body>
      </body>
    </body>
  </worldbody>
</mujoco>
