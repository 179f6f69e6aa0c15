<!-- One e-puck (index $i): a body on planar joints (slide x, slide y, hinge yaw) at the
     floor, a grey visual cylinder, a collision sphere and the camera.

     Collision proxy: a sphere of the body radius at mid-height. Robots stay upright on
     the floor plane, so sphere-sphere and sphere-plane(wall) contacts are exactly the
     circle-circle and circle-line contacts of the upright cylinders, at a fraction of
     the cost of MJX's cylinder-cylinder SDF collision (docs/mjx.md). The sphere is in
     geom group 3, which the renderer hides. -->
    <body name="robot$i" pos="0 0 0">
      <joint name="x$i" type="slide" axis="1 0 0"/>
      <joint name="y$i" type="slide" axis="0 1 0"/>
      <joint name="yaw$i" type="hinge" axis="0 0 1"/>
      <inertial pos="0 0 $body_half" mass="$mass" diaginertia="$ixx $ixx $izz"/>
      <geom name="body$i" type="cylinder" size="$radius $body_half" pos="0 0 $body_half"
            material="robot" mass="0"/>
      <!-- A dark plate on the top marks the front in top views; it stands only 0.1 mm
           proud of the top, so it does not change what other cameras see. -->
      <geom name="front$i" type="box" size="0.012 0.006 0.0005" pos="0.02 0 $marker_z"
            material="robot_front" mass="0"/>
      <geom name="collide$i" type="sphere" size="$radius" pos="0 0 $body_half" group="3"
            contype="1" conaffinity="1" mass="0"/>
      <!-- MuJoCo cameras look along their local -z with +y up: xyaxes gives image right
           = the robot's right (-y) and image up = +z, so it looks along the heading. -->
      <camera name="cam$i" pos="$cam_x 0 $cam_z" xyaxes="0 -1 0 0 0 1" fovy="$fovy"
              resolution="$width $height_px"/>
    </body>
