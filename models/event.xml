<!-- One event (index $j): a mocap body with a non-colliding cylinder; its position and
     material (red, green or blue) are set by the renderer from the SimState. -->
    <body name="event$j" mocap="true" pos="$park_x $park_y 0">
      <geom name="event$j" type="cylinder" size="$radius $half_height" pos="0 0 $half_height"
            material="event_red"/>
    </body>
