<!-- Baby bottle warmer: a square warming chamber open at the top and a switch lever on the front. Model frame: origin on the table under the chamber's axis, x away from the user (the lever is on the -x face). Units: metres. -->
<mujoco model="bottle_warmer">
  <compiler angle="radian"/>
  <asset>
    <material name="shell" rgba="0.93 0.93 0.9 1" specular="0.3"/>
    <material name="trim" rgba="0.35 0.7 0.75 1" specular="0.3"/>
    <material name="dark" rgba="0.15 0.15 0.17 1" specular="0.2"/>
  </asset>
  <worldbody>
    <body name="bottle_warmer">
      <geom name="base" type="box" size="0.075 0.075 0.01" pos="0 0 0.01" material="trim"/>
      <geom name="wall_left" type="box" size="0.075 0.015 0.045" pos="0 0.06 0.065" material="shell"/>
      <geom name="wall_right" type="box" size="0.075 0.015 0.045" pos="0 -0.06 0.065" material="shell"/>
      <geom name="wall_front" type="box" size="0.015 0.045 0.045" pos="-0.06 0 0.065" material="shell"/>
      <geom name="wall_back" type="box" size="0.015 0.045 0.045" pos="0.06 0 0.065" material="shell"/>
      <geom name="heater_plate" type="cylinder" size="0.035 0.001" pos="0 0 0.021" material="dark"/>
      <geom name="lever_guide" type="box" size="0.004 0.012 0.03" pos="-0.079 0 0.07" material="dark"/>
      <site name="chamber_opening" pos="0 0 0.11" size="0.005" rgba="0 1 0 0"/>
      <body name="lever_body" pos="-0.099 0 0.09">
        <joint name="lever_slide" type="slide" axis="0 0 -1" range="0 0.04" stiffness="120" springref="0" damping="3" armature="0.01"/>
        <geom name="lever_tab" type="box" size="0.016 0.012 0.005" material="trim" mass="0.02" friction="1 0.02 0.001"/>
        <site name="lever_top" pos="0 0 0.005" size="0.004" rgba="1 0 1 0"/>
      </body>
    </body>
  </worldbody>
  <equality>
    <joint name="lever_latch" joint1="lever_slide" polycoef="0.034 0 0 0 0" active="false"/>
  </equality>
  <contact>
    <exclude body1="bottle_warmer" body2="lever_body"/>
  </contact>
</mujoco>
