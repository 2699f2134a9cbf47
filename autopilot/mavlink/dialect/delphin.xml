<?xml version="1.0"?>
<!--
  The delphin-autopilot MAVLink dialect: MAVLink's common set plus the messages this project
  uses that the common.xml shipped with pymavlink 2.4.50 lacks. The MAVLink standard defines
  ESC_STATUS in its own common.xml; the definition below is that one, field for field (same
  id, names, types and order, hence the same CRC extra and wire layout: tests/unit/test_dialect.py
  checks them against the standard's figures).

  AVAILABLE_MODES, CURRENT_MODE and MAV_MODE_PROPERTY are the standard's (its development set,
  which pymavlink ships as development.xml), field for field, so that ground stations that ask
  for the vehicle's modes get its own names.

  MAV_CMD_NAV_IDENTIFY is the project's own mission item (autopilot/mavlink/mission_items.py,
  autopilot/core/vehicle/excitation.py). Its id is in the range MAVLink leaves to dialects (common.xml
  takes 0-39999; ASLUAV 40001-41999, ardupilotmega 42000-42999 and storm32 60000 and up are
  taken), in a block no dialect pymavlink ships uses; build.py stops if one comes to.

  The "common.xml" included here is pymavlink's with the extension fields of
  common_extensions.xml added: build.py writes it, beside a copy of this file, into
  message_definitions/v1.0/ and runs mavgen there.
-->
<mavlink>
  <include>common.xml</include>
  <enums>
    <enum name="MAV_MODE_PROPERTY" bitmask="true">
      <description>Mode properties.</description>
      <entry value="1" name="MAV_MODE_PROPERTY_ADVANCED">
        <description>If set, this mode is an advanced mode.</description>
      </entry>
      <entry value="2" name="MAV_MODE_PROPERTY_NOT_USER_SELECTABLE">
        <description>If set, this mode should not be added to the list of selectable modes.</description>
      </entry>
    </enum>
    <enum name="MAV_CMD">
      <entry value="46100" name="MAV_CMD_NAV_IDENTIFY" hasLocation="false" isDestination="true">
        <description>System identification manoeuvre at a depth: hold the depth until settled (within 0.2 m for 20 s), then step the sum and the difference of the two vertical thrusts around hover (pseudo-random binary sequences held 5 s and 7 s per value), inside the thrust limits and a safe depth band, for param1 seconds. Frames and z as MAV_CMD_NAV_WAYPOINT (z = -depth).</description>
        <param index="1" label="Duration" units="s" minValue="0">Time of the steps after the settle.</param>
        <param index="2" label="Band" units="m" minValue="0">Safe depth band about z: beyond half of it the heave step pushes back, beyond it the depth controller flies until back within half (0: 0.5 m).</param>
        <param index="3" label="Sum step" units="N" minValue="0">Step on the sum of the two thrusts about hover.</param>
        <param index="4" label="Difference step" units="N" minValue="0">Step on the rear minus the front thrust about hover (nose-up for positive).</param>
        <param index="5">Empty</param>
        <param index="6">Empty</param>
        <param index="7" label="Altitude" units="m">Altitude relative to the frame's datum: minus the depth of the manoeuvre.</param>
      </entry>
    </enum>
  </enums>
  <messages>
    <message id="291" name="ESC_STATUS">
      <description>ESC information for higher rate streaming: speed, voltage and current of up to four ESCs. The board sends the thruster speeds in it.</description>
      <field type="uint8_t" name="index">Index of the first ESC in this message (ESCs are indexed in motor order).</field>
      <field type="uint64_t" name="time_usec" units="us">Timestamp (UNIX epoch or time since system boot).</field>
      <field type="int32_t[4]" name="rpm" units="rpm">Reported speed of each ESC's motor (negative for reverse rotation).</field>
      <field type="float[4]" name="voltage" units="V">Voltage measured by each ESC.</field>
      <field type="float[4]" name="current" units="A">Current measured by each ESC.</field>
    </message>
    <message id="435" name="AVAILABLE_MODES">
      <description>Get information about a particular flight mode. The message can be enumerated or requested for a particular mode using MAV_CMD_REQUEST_MESSAGE: 0 in param2 for every mode, else the index of one.</description>
      <field type="uint8_t" name="number_modes">The total number of available modes for the current vehicle type.</field>
      <field type="uint8_t" name="mode_index">The current mode index within number_modes, indexed from 1.</field>
      <field type="uint8_t" name="standard_mode" enum="MAV_STANDARD_MODE">Standard mode.</field>
      <field type="uint32_t" name="custom_mode">A bitfield for use for autopilot-specific flags</field>
      <field type="uint32_t" name="properties" enum="MAV_MODE_PROPERTY">Mode properties.</field>
      <field type="char[35]" name="mode_name">Name of custom mode, with null termination character. Should be omitted for standard modes.</field>
    </message>
    <message id="436" name="CURRENT_MODE">
      <description>Get the current mode. Emitted on any mode change, and broadcast at low rate (nominally 0.5 Hz).</description>
      <field type="uint8_t" name="standard_mode" enum="MAV_STANDARD_MODE">Standard mode.</field>
      <field type="uint32_t" name="custom_mode">A bitfield for use for autopilot-specific flags</field>
      <field type="uint32_t" name="intended_custom_mode" invalid="0">The custom_mode of the mode that was last commanded by the user. It will be different if the vehicle is unable to enter the intended mode, or has left that mode due to a failsafe condition. 0 indicates the intended custom mode is unknown/not supplied</field>
    </message>
  </messages>
</mavlink>
