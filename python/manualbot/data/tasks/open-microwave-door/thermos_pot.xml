<!-- Electric thermos pot (thesis Text 1). Model frame: origin on the table under the pot's axis, x pointing away from the spout side (the spout and keys face -x). Units: metres. -->
<mujoco model="thermos_pot">
  <compiler angle="radian" />
  <asset>
    <material name="pot" rgba="0.85 0.85 0.82 1" specular="0.3" />
    <material name="pot_dark" rgba="0.2 0.2 0.22 1" specular="0.3" />
    <material name="steel" rgba="0.7 0.72 0.75 1" specular="0.3" />
    <material name="key_lock" rgba="0.15 0.55 0.2 1" specular="0.3" />
    <material name="key_push" rgba="0.95 0.6 0.1 1" specular="0.3" />
  </asset>
  <worldbody>
    <body name="thermos_pot" pos="0 0 0">
      <geom name="pot_body" type="cylinder" size="0.08 0.15" pos="0 0 0.15" material="pot" contype="1" conaffinity="1" />
      <geom name="pot_base" type="cylinder" size="0.088 0.01" pos="0 0 0.01" material="pot_dark" contype="1" conaffinity="1" />
      <geom name="pot_lid" type="cylinder" size="0.084 0.015" pos="0 0 0.315" material="pot_dark" contype="1" conaffinity="1" />
      <site name="pot" pos="0 0 0.15" size="0.01" rgba="0 0 0 0" />
      <geom name="spout_arm" type="box" size="0.045 0.015 0.012" pos="-0.105 0 0.17" material="pot_dark" contype="1" conaffinity="1" />
      <geom name="spout_nozzle" type="cylinder" size="0.011 0.012" pos="-0.15 0 0.162" material="steel" contype="1" conaffinity="1" />
      <site name="spout" pos="-0.15 0 0.15" size="0.005" rgba="0 0 1 0" />
      <geom name="water_stream" type="cylinder" size="0.005 0.075" pos="-0.15 0 0.075" rgba="0.35 0.6 0.95 0" contype="0" conaffinity="0" group="1" />
      <geom name="key_panel" type="box" size="0.02 0.05 0.03" pos="-0.1 0 0.235" material="pot_dark" contype="1" conaffinity="1" />
      <body name="lock_key_body" pos="-0.125 -0.028 0.235">
        <joint name="lock_key_slide" type="slide" axis="1 0 0" range="0 0.01" limited="true" stiffness="250" springref="0" damping="4" armature="0.01" />
        <geom name="lock_key_geom" type="box" size="0.006 0.012 0.012" material="key_lock" mass="0.01" friction="1 0.02 0.001" contype="1" conaffinity="1" />
        <site name="lock_key" pos="-0.006 -0 -0" size="0.004" rgba="1 0 1 0" />
      </body>
      <body name="push_key_body" pos="-0.125 0.028 0.235">
        <joint name="push_key_slide" type="slide" axis="1 0 0" range="0 0.01" limited="true" stiffness="250" springref="0" damping="4" armature="0.01" />
        <geom name="push_key_geom" type="box" size="0.006 0.012 0.012" material="key_push" mass="0.01" friction="1 0.02 0.001" contype="1" conaffinity="1" />
        <site name="push_key" pos="-0.006 -0 -0" size="0.004" rgba="1 0 1 0" />
      </body>
    </body>
  </worldbody>
  <contact>
    <exclude body1="thermos_pot" body2="lock_key_body" />
    <exclude body1="thermos_pot" body2="push_key_body" />
  </contact>
</mujoco>
