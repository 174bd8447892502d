<!-- Single-serve pod coffee brewer (thesis Text 3 kind). Model frame: origin on the table under the brewer's centre, x away from the user (the dispenser, the BREW button and the facing's handle are on the -x side). The front facing is a lid hinged at the back of the top; under it the pod housing, a well in the top. Units: metres. -->
<mujoco model="coffee_brewer">
  <compiler angle="radian"/>
  <asset>
    <material name="body" rgba="0.18 0.18 0.2 1" specular="0.3"/>
    <material name="facing" rgba="0.55 0.56 0.6 1" specular="0.4"/>
    <material name="steel" rgba="0.72 0.73 0.75 1" specular="0.5"/>
    <material name="brew" rgba="0.9 0.45 0.1 1" specular="0.3"/>
    <material name="tray" rgba="0.3 0.3 0.32 1" specular="0.3"/>
  </asset>
  <worldbody>
    <body name="coffee_brewer">
      <geom name="lower_block" type="box" size="0.09 0.08 0.0675" pos="0 0 0.0675" material="body"/>
      <geom name="ring_front" type="box" size="0.01 0.08 0.0125" pos="-0.08 0 0.1475" material="body"/>
      <geom name="ring_back" type="box" size="0.04 0.08 0.0125" pos="0.03 0 0.1475" material="body"/>
      <geom name="ring_left" type="box" size="0.03 0.025 0.0125" pos="-0.04 0.055 0.1475" material="body"/>
      <geom name="ring_right" type="box" size="0.03 0.025 0.0125" pos="-0.04 -0.055 0.1475" material="body"/>
      <geom name="hinge_block" type="box" size="0.015 0.08 0.02" pos="0.075 0 0.18" material="body"/>
      <site name="pod_housing" pos="-0.04 0 0.16" size="0.005" rgba="0 1 0 0"/>
      <geom name="spout_arm" type="box" size="0.025 0.015 0.008" pos="-0.11 0 0.13" material="body"/>
      <geom name="spout_nozzle" type="cylinder" size="0.008 0.008" pos="-0.13 0 0.118" material="steel"/>
      <site name="dispenser" pos="-0.13 0 0.109" size="0.005" rgba="0 0 1 0"/>
      <geom name="drip_tray" type="box" size="0.05 0.05 0.003" pos="-0.13 0 0.003" material="tray" contype="0" conaffinity="0"/>
      <body name="brew_body" pos="-0.096 0.062 0.125">
        <joint name="brew_slide" type="slide" axis="1 0 0" range="0 0.008" stiffness="250" springref="0" damping="4" armature="0.01"/>
        <geom name="brew_geom" type="box" size="0.006 0.013 0.01" material="brew" mass="0.01" friction="1 0.02 0.001"/>
        <site name="brew_face" pos="-0.006 0 0" size="0.004" rgba="1 0 1 0"/>
      </body>
      <body name="facing" pos="0.085 0 0.20">
        <joint name="facing_hinge" type="hinge" axis="0 1 0" range="0 1.2" damping="0.2" armature="0.005" frictionloss="1.5" solimpfriction="0.99 0.999 0.001" solreffriction="0.004 1"/>
        <geom name="facing_panel" type="box" size="0.1 0.075 0.004" pos="-0.1 0 0.004" material="facing" mass="0.12"/>
        <geom name="facing_post" type="box" size="0.011 0.005 0.004" pos="-0.211 0 0.004" material="steel"/>
        <geom name="facing_bar" type="capsule" size="0.008 0.025" pos="-0.222 0 -0.015" material="steel"/>
        <site name="facing_handle" pos="-0.222 0 -0.02" size="0.004"/>
      </body>
      <site name="facing_axis" pos="0.085 0 0.20" size="0.004"/>
    </body>
  </worldbody>
  <contact>
    <exclude body1="coffee_brewer" body2="brew_body"/>
    <exclude body1="coffee_brewer" body2="facing"/>
  </contact>
</mujoco>
