<?xml version="1.0" encoding="UTF-8" standalone="yes"?>
<!-- jpscore geometry (format of jpscore_geometry.md): one 4 m x 4 m room, exit door in
     the east wall between y = 1 and y = 3, one table as an obstacle. -->
<geometry version="0.8" caption="corridor" unit="m">
  <rooms>
    <room id="0" caption="hall">
      <subroom id="0" caption="main" class="floor">
        <polygon caption="wall">
          <vertex px="4.0" py="3.0"/>
          <vertex px="4.0" py="4.0"/>
          <vertex px="0.0" py="4.0"/>
          <vertex px="0.0" py="0.0"/>
          <vertex px="4.0" py="0.0"/>
          <vertex px="4.0" py="1.0"/>
        </polygon>
        <obstacle id="0" caption="table" height="1.0">
          <polygon>
            <vertex px="3.3" py="0.2"/>
            <vertex px="3.6" py="0.2"/>
          </polygon>
          <polygon>
            <vertex px="3.6" py="0.2"/>
            <vertex px="3.6" py="0.5"/>
            <vertex px="3.3" py="0.5"/>
            <vertex px="3.3" py="0.2"/>
          </polygon>
        </obstacle>
      </subroom>
    </room>
  </rooms>
  <transitions>
    <transition id="0" caption="main exit" type="emergency" room1_id="0" subroom1_id="0"
                room2_id="-1" subroom2_id="-1">
      <vertex px="4.0" py="1.0"/>
      <vertex px="4.0" py="3.0"/>
    </transition>
  </transitions>
</geometry>
