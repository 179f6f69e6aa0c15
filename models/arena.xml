<!-- Arena: floor, four walls, lights, a top-down camera; robots and events are
     filled in by mjxswarm.physics.mjx.mjcf() from epuck.xml and event.xml.
     Dollar-sign placeholders are string.Template fields (lengths in metres, time in seconds).

     Why these options (measured effects in docs/mjx.md):
     - no gravity, planar joints: robots never leave the floor plane, so floor contact
       would only cost solver rows;
     - Euler integrator with eulerdamp off: no joint damping, and the velocity
       actuators' gain is chosen dead-beat for one timestep (kv = mass / timestep);
     - Newton solver, few iterations: at most a few active frictionless contacts;
     - walls are planes (MJX has no box-cylinder pair); only robot-robot and
       robot-wall pairs can collide (contype/conaffinity bits). -->
<mujoco model="mjxswarm_arena">
  <compiler angle="radian" autolimits="true"/>
  <option timestep="$timestep" gravity="0 0 0" integrator="$integrator" solver="Newton"
          iterations="$iterations" ls_iterations="$ls_iterations" cone="pyramidal">
    <flag eulerdamp="$eulerdamp" frictionloss="disable" limit="disable" equality="disable"
          spring="disable" damper="disable" clampctrl="disable" sensor="disable"
          warmstart="$warmstart"/>
  </option>
  <visual>
    <!-- offsamples=0: no multisampling, so every pixel is one crisp sample at its centre,
         as in the analytic camera. znear/zfar are in units of the model extent, fixed
         below to the arena size: the near plane at 0.16 mm clips nothing a camera sees
         (at 1.6 mm it clipped events grazed from 1-2 mm away). -->
    <quality offsamples="0"/>
    <map znear="0.0001" zfar="5"/>
    <global offwidth="1024" offheight="1024"/>
    <headlight ambient="0.35 0.35 0.35" diffuse="0.4 0.4 0.4" specular="0 0 0"/>
  </visual>
  <statistic extent="$arena" center="0 0 0"/>
  <default>
    <geom contype="0" conaffinity="0" condim="1" solref="$solref" solimp="$solimp"/>
  </default>
  <asset>
    <!-- Events: emission 1 and no specular make a lit event pixel's own channel saturate
         (255) with the other two at 0, so the ">= 250" rule labels it exactly. -->
    <material name="event_red" rgba="1 0 0 1" emission="1" specular="0" shininess="0" reflectance="0"/>
    <material name="event_green" rgba="0 1 0 1" emission="1" specular="0" shininess="0" reflectance="0"/>
    <material name="event_blue" rgba="0 0 1 1" emission="1" specular="0" shininess="0" reflectance="0"/>
    <!-- Everything else stays well under 250 in every channel under the headlight. -->
    <material name="robot" rgba="0.45 0.45 0.45 1" specular="0" shininess="0" reflectance="0"/>
    <material name="robot_front" rgba="0.25 0.3 0.25 1" specular="0" shininess="0" reflectance="0"/>
    <material name="floor" rgba="0.55 0.55 0.5 1" specular="0" shininess="0" reflectance="0"/>
    <material name="wall" rgba="0.35 0.35 0.4 1" specular="0" shininess="0" reflectance="0"/>
  </asset>
  <worldbody>
    <light pos="0 0 3" dir="0 0 -1" directional="true" diffuse="0.2 0.2 0.2" specular="0 0 0" castshadow="false"/>
    <geom name="floor" type="plane" size="$half $half 0.01" material="floor"/>
    <!-- Walls: planes whose normals (local +z) point into the arena. Planes collide with
         the robots' collision spheres; their visual quad is WALL_HEIGHT (mjx.py) tall. -->
    <geom name="wall_px" type="plane" pos="$half 0 $wall_half" zaxis="-1 0 0" size="$wall_half $half 0.01"
          material="wall" contype="0" conaffinity="1"/>
    <geom name="wall_nx" type="plane" pos="-$half 0 $wall_half" zaxis="1 0 0" size="$wall_half $half 0.01"
          material="wall" contype="0" conaffinity="1"/>
    <geom name="wall_py" type="plane" pos="0 $half $wall_half" zaxis="0 -1 0" size="$half $wall_half 0.01"
          material="wall" contype="0" conaffinity="1"/>
    <geom name="wall_ny" type="plane" pos="0 -$half $wall_half" zaxis="0 1 0" size="$half $wall_half 0.01"
          material="wall" contype="0" conaffinity="1"/>
    <!-- orthographic: fovy is the view height (m); tall events stay discs from above -->
    <camera name="top" pos="0 0 2" xyaxes="1 0 0 0 1 0" projection="orthographic" fovy="$top_fovy"/>
$robots
$events
  </worldbody>
  <actuator>
$actuators
  </actuator>
</mujoco>
