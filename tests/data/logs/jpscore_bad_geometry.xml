<?xml version="1.0" encoding="UTF-8"?>
<geometry version="0.8">
  <rooms>
    <room id="0">
      <subroom id="0">
        <polygon caption="wall">
          <vertex px="4.0" py="three"/>
          <vertex px="4.0" py="4.0"/>
        </polygon>
      </subroom>
    </room>
  </rooms>
</geometry>
