<mujoco model="lapservo_arena">
  <!-- The operating room and the patient, without the robot and the liver (lapservo.scene.compose
       adds those). Positions here are defaults; build_scene moves the patient so that the scope's
       home pose passes the trocar and sees the liver at the working distance.
       Flex elasticity needs the Euler (or discrete) integrator (DESIGN.md). -->
  <compiler angle="radian" autolimits="true"/>
  <option timestep="0.001" integrator="Euler" gravity="0 0 -9.81"/>
  <visual>
    <global offwidth="1280" offheight="960"/>
    <!-- no headlight: the laparoscope's tip light is the only strong light inside the abdomen -->
    <headlight ambient="0.08 0.08 0.08" diffuse="0 0 0" specular="0 0 0"/>
    <map znear="0.002" zfar="30"/>
    <quality shadowsize="2048" offsamples="0"/>
  </visual>
  <asset>
    <texture name="floor_tex" type="2d" builtin="checker" rgb1="0.25 0.27 0.3" rgb2="0.2 0.22 0.25"
             width="256" height="256"/>
    <material name="floor_mat" texture="floor_tex" texrepeat="8 8"/>
    <material name="table_mat" rgba="0.35 0.45 0.5 1"/>
    <material name="wall_mat" rgba="0.75 0.45 0.42 1" specular="0.2"/>
    <material name="peritoneum_mat" rgba="0.55 0.25 0.22 1" specular="0.3"/>
    <material name="trocar_mat" rgba="0.15 0.15 0.17 1" specular="0.6"/>
    <material name="probe_mat" rgba="0.7 0.72 0.75 1" specular="0.9" shininess="0.8"/>
  </asset>
  <worldbody>
    <light name="room" pos="0 0 3" dir="0 0 -1" directional="true" diffuse="0.3 0.3 0.3"
           castshadow="false"/>
    <geom name="floor" type="plane" size="3 3 0.05" material="floor_mat" contype="0"
          conaffinity="0"/>
    <body name="patient" pos="0.55 0 0">
      <!-- operating table under the patient: visual only -->
      <geom name="table" type="box" pos="0 0 0.02" size="0.3 0.9 0.02" material="table_mat"
            contype="0" conaffinity="0"/>
      <!-- posterior abdominal wall (peritoneum) the liver rests on: visual only -->
      <geom name="posterior_wall" type="box" pos="0 0 0.06" size="0.25 0.3 0.02"
            material="peritoneum_mat" contype="0" conaffinity="0"/>
    </body>
    <body name="abdominal_wall" pos="0.5 0 0.3">
      <!-- insufflated anterior abdominal wall: a slab with the trocar; the scope passes through
           it (visual only, the trocar constraint lives in the IK) -->
      <geom name="abdominal_wall" type="box" pos="0 0 0.015" size="0.22 0.28 0.015"
            material="wall_mat" contype="0" conaffinity="0" group="1"/>
      <geom name="trocar" type="cylinder" size="0.008 0.025" material="trocar_mat" contype="0"
            conaffinity="0"/>
      <site name="trocar" size="0.004" rgba="1 0.8 0 1" group="3"/>
    </body>
    <body name="probe" mocap="true" pos="0.55 0.5 -0.5">
      <!-- instrument (a flat retractor paddle on a shaft), moved by lapservo.scene.deform.Probe;
           the paddle face is normal to the body z axis, the shaft goes up +z -->
      <geom name="probe_tip" type="cylinder" size="0.015 0.003" material="probe_mat" contype="2"
            conaffinity="0" condim="3" friction="0.3"/>
      <geom name="probe_shaft" type="capsule" fromto="0 0 0.003 0 0 0.25" size="0.0025"
            material="probe_mat" contype="0" conaffinity="0"/>
    </body>
  </worldbody>
</mujoco>
