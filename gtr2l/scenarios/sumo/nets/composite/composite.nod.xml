<?xml version="1.0" encoding="UTF-8"?>
<!-- Scenario 4, the long composite route. The ego drives east from A: straight through the unsignalised
     junction J1, half way round the roundabout (centre 250,0, radius 30 m), straight through the unsignalised
     junction J2, right at the signalised junction J3, down the on-ramp K-M onto the westbound highway (HE -> HW,
     the ramp joining on its right), and along it to the goal 100 m before HW. The ego's road is the major road
     at J1 and J2. -->
<nodes>
    <node id="A" x="-300.0" y="0.0" type="dead_end"/>
    <node id="J1" x="0.0" y="0.0" type="priority"/>
    <node id="J1N" x="0.0" y="150.0" type="dead_end"/>
    <node id="J1S" x="0.0" y="-150.0" type="dead_end"/>
    <node id="RW" x="220.0" y="0.0" type="priority"/>
    <node id="RS" x="250.0" y="-30.0" type="priority"/>
    <node id="RE" x="280.0" y="0.0" type="priority"/>
    <node id="RN" x="250.0" y="30.0" type="priority"/>
    <node id="RNN" x="250.0" y="180.0" type="dead_end"/>
    <node id="RSS" x="250.0" y="-180.0" type="dead_end"/>
    <node id="J2" x="500.0" y="0.0" type="priority"/>
    <node id="J2N" x="500.0" y="150.0" type="dead_end"/>
    <node id="J2S" x="500.0" y="-150.0" type="dead_end"/>
    <node id="J3" x="750.0" y="0.0" type="traffic_light"/>
    <node id="J3N" x="750.0" y="150.0" type="dead_end"/>
    <node id="J3E" x="950.0" y="0.0" type="dead_end"/>
    <node id="K" x="750.0" y="-250.0" type="priority"/>
    <node id="HE" x="1300.0" y="-400.0" type="dead_end"/>
    <node id="M" x="600.0" y="-400.0" type="priority"/>
    <node id="M2" x="350.0" y="-400.0" type="priority"/>
    <node id="HW" x="-450.0" y="-400.0" type="dead_end"/>
</nodes>
