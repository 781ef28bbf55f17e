<?xml version="1.0" encoding="UTF-8"?>
<!-- README example: a set with two mistakes (wspc validate lists both, exits 2). -->
<workspace_set>
  <workspace number="1" name="one">
    <origin x="0" y="0" z="0" yaw="0" pitch="0" roll="0"/>
    <dimensions x="100" y="100" z="100"/>
    <exit_points>
      <point ws_num="2" x="100" y="50" z="60"/>
      <point ws_num="3" x="100" y="50" z="50"/>
    </exit_points>
    <tolerance radius="5"/>
  </workspace>
  <workspace number="2" name="two">
    <origin x="300" y="0" z="0" yaw="0" pitch="0" roll="0"/>
    <dimensions x="100" y="120" z="100"/>
    <entry_points>
      <!-- inside the box, not on its surface -->
      <point ws_num="1" x="50" y="60" z="20"/>
    </entry_points>
    <tolerance radius="5"/>
  </workspace>
</workspace_set>
