<mujoco model="lapservo_liver_flex">
  <!-- The liver soft body alone (written by lapservo.scene.liver_flex.standalone_xml).
       Posterior-inferior nodes pinned to the mocap body liver_base; E, nu from PARAMETERS.md.
       Flex elasticity needs the Euler (or discrete) integrator. -->
  <option timestep="0.001" integrator="Euler" gravity="0 0 0"/>
  <asset>
    <texture name="liver_texture" type="2d" file="assets/liver_texture.png"/>
    <material name="liver_material" texture="liver_texture" specular="0.5" shininess="0.6"/>
  </asset>
  <worldbody>
    <light name="top" pos="0 0 0.4" dir="0 0 -1"/>
    <camera name="top" pos="0 0 0.30" xyaxes="1 0 0 0 1 0" fovy="45"/>
    <body name="liver_base" mocap="true">
      <flexcomp name="liver" type="mesh" file="assets/liver_coarse.obj" dim="3" dof="trilinear"
                cellcount="3 3 2"
                origin="-0.000029 0.006161 0.000449" radius="0.001"
                mass="1.3000" material="liver_material">
        <contact contype="1" conaffinity="3" selfcollide="none" solref="0.004 1"/>
        <elasticity young="5000.0" poisson="0.4" damping="0.05"/>
        <pin gridrange="0 0 0 3 2 0"/>
      </flexcomp>
    </body>
  </worldbody>
</mujoco>
