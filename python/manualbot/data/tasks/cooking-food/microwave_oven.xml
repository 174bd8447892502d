<!-- Microwave oven, control panel right of the door's hinge (seen from the front). Model frame: origin on the table under the oven's centre, the door faces -x. The equality 'door_latch' holds the door shut; the task's behaviour releases it. -->
<mujoco model="microwave_oven">
  <compiler angle="radian" />
  <asset>
    <material name="steel" rgba="0.7 0.72 0.75 1" specular="0.3" />
    <material name="micro" rgba="0.9 0.9 0.9 1" specular="0.3" />
    <material name="glass" rgba="0.15 0.15 0.18 1" specular="0.3" />
    <material name="button" rgba="0.1 0.1 0.1 1" specular="0.3" />
  </asset>
  <worldbody>
    <body name="microwave" pos="0 0 0">
      <geom name="mw_back" type="box" size="0.01 0.22 0.14" pos="0.16 0 0.14" material="micro" contype="1" conaffinity="1" />
      <geom name="mw_top" type="box" size="0.17 0.22 0.01" pos="0 0 0.27" material="micro" contype="1" conaffinity="1" />
      <geom name="mw_bottom" type="box" size="0.17 0.22 0.01" pos="0 0 0.01" material="micro" contype="1" conaffinity="1" />
      <geom name="mw_left" type="box" size="0.17 0.01 0.14" pos="0 0.21 0.14" material="micro" contype="1" conaffinity="1" />
      <geom name="mw_right" type="box" size="0.17 0.01 0.14" pos="0 -0.21 0.14" material="micro" contype="1" conaffinity="1" />
      <geom name="mw_panel" type="box" size="0.01 0.05 0.14" pos="-0.16 -0.17 0.14" material="micro" contype="1" conaffinity="1" />
      <geom name="mw_turntable" type="cylinder" size="0.1 0.003" pos="0 -0.03 0.023" material="glass" contype="0" conaffinity="0" group="1" />
      <body name="microwave_button_body" pos="-0.175 -0.17 0.11">
        <joint name="microwave_button_slide" type="slide" axis="1 0 0" range="0 0.01" limited="true" stiffness="250" springref="0" damping="4" armature="0.01" />
        <geom name="microwave_button_geom" type="box" size="0.006 0.015 0.01" material="button" mass="0.01" friction="1 0.02 0.001" contype="1" conaffinity="1" />
        <site name="microwave_button" pos="-0.006 -0 -0" size="0.004" rgba="1 0 1 0" />
      </body>
      <body name="microwave_door" pos="-0.18 -0.12 0">
        <joint name="door_hinge" type="hinge" axis="0 0 1" range="0 1.91986" limited="true" damping="0.15" armature="0.005" frictionloss="0.02" />
        <geom name="door_panel" type="box" size="0.01 0.17 0.135" pos="0 0.17 0.14" material="micro" mass="0.8" contype="1" conaffinity="1" />
        <geom name="door_window" type="box" size="0.001 0.13 0.1" pos="-0.011 0.16 0.14" material="glass" contype="0" conaffinity="0" group="1" />
        <geom name="door_handle_bar" type="capsule" size="0.008 0.06" pos="-0.04 0.31 0.14" material="steel" friction="1.2 0.02 0.002" contype="1" conaffinity="1" />
        <geom name="door_handle_post1" type="box" size="0.015 0.005 0.005" pos="-0.025 0.31 0.19" material="steel" contype="1" conaffinity="1" />
        <geom name="door_handle_post2" type="box" size="0.015 0.005 0.005" pos="-0.025 0.31 0.09" material="steel" contype="1" conaffinity="1" />
        <site name="door_handle" pos="-0.04 0.31 0.14" size="0.005" rgba="1 0 0 0" />
      </body>
      <site name="door_hinge_site" pos="-0.18 -0.12 0.14" size="0.005" rgba="1 0 0 0" />
    </body>
  </worldbody>
  <contact>
    <exclude body1="microwave" body2="microwave_button_body" />
    <exclude body1="microwave" body2="microwave_door" />
  </contact>
  <equality>
    <joint name="door_latch" joint1="door_hinge" polycoef="0 0 0 0 0" />
  </equality>
</mujoco>
