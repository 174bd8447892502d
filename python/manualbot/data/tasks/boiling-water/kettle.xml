<!-- Cordless electric kettle on its power base, with a jug tray beside it. Model frame: origin on the table under the kettle's axis, x away from the user (the lid's handle and the switch are on the -x side; the lid is hinged on the +y side of the top). Units: metres. -->
<mujoco model="kettle">
  <compiler angle="radian"/>
  <asset>
    <material name="steel" rgba="0.74 0.75 0.78 1" specular="0.6"/>
    <material name="black" rgba="0.12 0.12 0.13 1" specular="0.3"/>
    <material name="lid" rgba="0.2 0.2 0.22 1" specular="0.4"/>
    <material name="switch" rgba="0.15 0.35 0.8 1" specular="0.3"/>
    <material name="tray" rgba="0.55 0.42 0.3 1" specular="0.1"/>
  </asset>
  <worldbody>
    <body name="kettle">
      <geom name="power_base" type="cylinder" size="0.085 0.006" pos="0 0 0.006" material="black"/>
      <geom name="jug_body" type="cylinder" size="0.07 0.085" pos="0 0 0.097" material="steel"/>
      <geom name="rim" type="cylinder" size="0.072 0.002" pos="0 0 0.183" material="black"/>
      <geom name="handle_grip" type="box" size="0.012 0.016 0.065" pos="0.1 0 0.11" material="black"/>
      <geom name="handle_top" type="box" size="0.02 0.016 0.01" pos="0.08 0 0.17" material="black"/>
      <geom name="handle_foot" type="box" size="0.02 0.016 0.01" pos="0.08 0 0.05" material="black"/>
      <geom name="switch_guide" type="box" size="0.005 0.014 0.025" pos="-0.049 0.06 0.05" material="black"/>
      <geom name="jug_tray" type="box" size="0.07 0.07 0.003" pos="0.04 -0.25 0.003" material="tray" contype="0" conaffinity="0"/>
      <site name="tray" pos="0.04 -0.25 0" size="0.005" rgba="0 1 0 0"/>
      <site name="fill_opening" pos="0 -0.045 0.185" size="0.005" rgba="0 0 1 0"/>
      <site name="lid_axis" pos="0 0.05 0.185" size="0.004"/>
      <body name="lid" pos="0 0.05 0.185">
        <joint name="lid_hinge" type="hinge" axis="-1 0 0" range="0 1.5" damping="0.1" armature="0.005" frictionloss="0.3" solimpfriction="0.99 0.999 0.001" solreffriction="0.004 1"/>
        <geom name="lid_panel" type="box" size="0.05 0.05 0.004" pos="0 -0.05 0.004" material="lid" mass="0.08"/>
        <geom name="lid_post" type="box" size="0.0275 0.005 0.004" pos="-0.0775 -0.05 0.004" material="black"/>
        <geom name="lid_stem" type="capsule" size="0.004 0.01" pos="-0.105 -0.05 -0.008" material="black"/>
        <geom name="lid_knob" type="sphere" size="0.011" pos="-0.105 -0.05 -0.026" material="black"/>
        <site name="lid_handle" pos="-0.105 -0.05 -0.026" size="0.004"/>
      </body>
      <body name="switch_body" pos="-0.07 0.06 0.06">
        <joint name="switch_slide" type="slide" axis="0 0 -1" range="0 0.02" stiffness="200" springref="0" damping="3" armature="0.01"/>
        <geom name="switch_tab" type="box" size="0.016 0.012 0.005" material="switch" mass="0.02" friction="1 0.02 0.001"/>
        <site name="switch_top" pos="0 0 0.005" size="0.004" rgba="1 0 1 0"/>
      </body>
    </body>
  </worldbody>
  <equality>
    <joint name="switch_latch" joint1="switch_slide" polycoef="0.016 0 0 0 0" active="false"/>
  </equality>
  <contact>
    <exclude body1="kettle" body2="lid"/>
    <exclude body1="kettle" body2="switch_body"/>
  </contact>
</mujoco>
