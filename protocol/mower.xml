<?xml version="1.0"?>
<!--
  mowerd's MAVLink 2 dialect: what the perception daemon tells the mower's motor controller
  beyond the standard messages (OBSTACLE_DISTANCE, DISTANCE_SENSOR, HEARTBEAT, COMMAND_LONG).

  Message ids 44000-44099 are used: no dialect shipped with pymavlink uses that range
  (common < 13000, uAvionix 10001+, ardupilotmega 11000+, icarous 42000+, cubepilot 50001+,
  ualberta 52000+, storm32 60000+).  The build step (protocol/build.py) places pymavlink's
  common.xml (and its includes standard.xml, minimal.xml) next to this file before running mavgen.
-->
<mavlink>
  <include>common.xml</include>
  <version>3</version>
  <dialect>44</dialect>
  <enums>
    <enum name="MOWER_OBSTACLE_CLASS">
      <description>What the perception thinks an obstacle is.</description>
      <entry value="0" name="MOWER_OBSTACLE_CLASS_UNKNOWN">
        <description>Not classified.</description>
      </entry>
      <entry value="1" name="MOWER_OBSTACLE_CLASS_STATIC">
        <description>A static obstacle (stone, tree, wall, toy): drive around it.</description>
      </entry>
      <entry value="2" name="MOWER_OBSTACLE_CLASS_PEDESTRIAN">
        <description>A person: the perception may request a stop.</description>
      </entry>
    </enum>
    <enum name="MOWER_PERCEPTION_STATE">
      <description>Health of the perception.</description>
      <entry value="0" name="MOWER_PERCEPTION_STATE_OK">
        <description>Frames arrive and are processed in time.</description>
      </entry>
      <entry value="1" name="MOWER_PERCEPTION_STATE_DEGRADED">
        <description>Frames arrive but the perception is unsure, late or failed on the last frame.</description>
      </entry>
      <entry value="2" name="MOWER_PERCEPTION_STATE_CAMERA_LOST">
        <description>No frames from the camera: the perception is blind.</description>
      </entry>
    </enum>
    <enum name="MOWER_STOP_REASON" bitmask="true">
      <description>Why the perception requests a stop (bits may combine).</description>
      <entry value="1" name="MOWER_STOP_REASON_PEDESTRIAN">
        <description>A pedestrian is within the stop distance.</description>
      </entry>
      <entry value="2" name="MOWER_STOP_REASON_UNSURE">
        <description>The perception is not confident in the last frame (e.g. too little valid depth).</description>
      </entry>
      <entry value="4" name="MOWER_STOP_REASON_LATE">
        <description>The last frame took longer than the configured maximum latency.</description>
      </entry>
      <entry value="8" name="MOWER_STOP_REASON_CAMERA_LOST">
        <description>No frames from the camera.</description>
      </entry>
      <entry value="16" name="MOWER_STOP_REASON_ERROR">
        <description>The last frame failed to process.</description>
      </entry>
      <entry value="32" name="MOWER_STOP_REASON_SHUTDOWN">
        <description>The daemon is shutting down (the last status it sends).</description>
      </entry>
      <entry value="64" name="MOWER_STOP_REASON_NEAR_UNKNOWN">
        <description>Something may be nearer than the minimum range, where stereo depth is unknown (the OAK gives random values there); the OBSTACLE_DISTANCE sectors it covers are UINT16_MAX.</description>
      </entry>
    </enum>
  </enums>
  <messages>
    <message id="44000" name="MOWER_OBSTACLE">
      <description>One obstacle of one processed frame, with the sizes no standard message carries. Sent for every obstacle of every frame, nearest first; index/count tell the receiver when a frame's list is complete.</description>
      <field type="uint64_t" name="time_usec" units="us">Capture time of the frame (camera clock).</field>
      <field type="uint32_t" name="frame">Frame number.</field>
      <field type="uint16_t" name="track_id">Obstacle id, stable across frames while the obstacle is tracked.</field>
      <field type="uint8_t" name="index">Index of this obstacle in the frame's list (0 = nearest).</field>
      <field type="uint8_t" name="count">Number of obstacles in this frame.</field>
      <field type="uint8_t" name="obstacle_class" enum="MOWER_OBSTACLE_CLASS">Class of the obstacle.</field>
      <field type="float" name="distance" units="m">Horizontal distance on the ground from the point under the camera to the obstacle's nearest point.</field>
      <field type="float" name="bearing" units="deg">Bearing of the obstacle's centre, 0 straight ahead, positive to the right.</field>
      <field type="float" name="bearing_min" units="deg">Bearing of the obstacle's left edge.</field>
      <field type="float" name="bearing_max" units="deg">Bearing of the obstacle's right edge.</field>
      <field type="float" name="width" units="m">Extent across the mower's heading.</field>
      <field type="float" name="height" units="m">Top of the obstacle above the ground.</field>
      <field type="float" name="confidence">Confidence 0..1.</field>
    </message>
    <message id="44001" name="MOWER_PERCEPTION_STATUS">
      <description>Health of the perception, sent at 2 Hz or more even when no frames arrive. A controller that receives none for its perception timeout (500 ms recommended) must stop the blades and hold.</description>
      <field type="uint64_t" name="time_usec" units="us">Time since the daemon started.</field>
      <field type="uint32_t" name="frames">Frames processed since start.</field>
      <field type="uint32_t" name="errors">Frames that failed to process since start.</field>
      <field type="float" name="fps" units="Hz">Processed frame rate over the last seconds.</field>
      <field type="float" name="latency" units="ms">Processing latency of the last frame.</field>
      <field type="float" name="nearest" units="m">Distance of the nearest obstacle in the last frame, NaN when none.</field>
      <field type="uint16_t" name="stop_reason" enum="MOWER_STOP_REASON" display="bitmask">Why a stop is requested (0 when not stopping).</field>
      <field type="uint8_t" name="state" enum="MOWER_PERCEPTION_STATE">Health of the perception.</field>
      <field type="uint8_t" name="stop">1 while the perception requests the mower to stop, else 0.</field>
      <field type="uint8_t" name="obstacle_count">Obstacles in the last frame.</field>
      <extensions/>
      <field type="int16_t" name="camera_temperature" units="cdegC">Camera chip temperature (OAK: the average of its sensors), INT16_MAX when unknown (no live camera, or not read yet).</field>
      <field type="uint32_t" name="camera_link_errors">Camera link errors (OAK: X_LINK errors, each followed by a reconnect) since start.</field>
    </message>
  </messages>
</mavlink>
