<?xml version="1.0" encoding="UTF-8"?>
<!-- Scenario 3: two signalised 4-way intersections J1 and J2, 470 m apart on an east-west arterial. The ego
     drives east from W through both to a goal 100 m before E. Side roads to the north and south of each. -->
<nodes>
    <node id="W" x="-250.0" y="0.0" type="dead_end"/>
    <node id="J1" x="0.0" y="0.0" type="traffic_light"/>
    <node id="J2" x="470.0" y="0.0" type="traffic_light"/>
    <node id="E" x="720.0" y="0.0" type="dead_end"/>
    <node id="N1" x="0.0" y="150.0" type="dead_end"/>
    <node id="S1" x="0.0" y="-150.0" type="dead_end"/>
    <node id="N2" x="470.0" y="150.0" type="dead_end"/>
    <node id="S2" x="470.0" y="-150.0" type="dead_end"/>
</nodes>
