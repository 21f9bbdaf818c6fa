<!-- Rigid laparoscope, attached by lapservo.scene.laparoscope to the Jaco wrist site.
     Frame "scope": origin at the wrist flange, +z along the shaft towards the tip.
     These are nominal sizes (10 mm x 0.33 m shaft, 45 deg fovy, 0 deg optics); the builder
     rewrites them from ArmConfig. Compiles on its own. Sources: ../../shared/PARAMETERS.md. -->
<mujoco model="laparoscope">
  <default>
    <default class="scope">
      <geom contype="1" conaffinity="1" condim="3" material="scope_metal" group="1"/>
      <site group="4" rgba="1 0.2 0.2 1" size="0.002"/>
    </default>
  </default>
  <asset>
    <material name="scope_metal" rgba="0.75 0.76 0.78 1" specular="0.8" shininess="0.8"/>
    <material name="scope_head" rgba="0.15 0.15 0.17 1" specular="0.3"/>
  </asset>
  <worldbody>
    <body name="scope" childclass="scope">
      <!-- camera head / coupler on the wrist flange -->
      <geom name="head" type="cylinder" size="0.02 0.03" pos="0 0 0.03" material="scope_head"
            mass="0.25"/>
      <!-- the shaft: pos/size rewritten by the builder -->
      <geom name="shaft" type="cylinder" size="0.005 0.165" pos="0 0 0.225" mass="0.15"/>
      <site name="shaft_base" pos="0 0 0.06"/>
      <site name="shaft_mid" pos="0 0 0.225"/>
      <site name="tip" pos="0 0 0.39"/>
      <!-- camera frame: MuJoCo camera axes (looks along its -z); 0 deg optics look along +z -->
      <camera name="camera" pos="0 0 0.39" quat="0 1 0 0" fovy="45"/>
      <site name="camera_site" pos="0 0 0.39" quat="0 1 0 0" size="0.003"/>
      <light name="tip_light" pos="0 0 0.39" dir="0 0 1" mode="fixed" directional="false"
             diffuse="0.9 0.9 0.85" specular="0.3 0.3 0.3" ambient="0.05 0.05 0.05"
             attenuation="1 0 0" cutoff="60" exponent="2" castshadow="false"/>
    </body>
  </worldbody>
</mujoco>
