<?xml version="1.0" encoding="UTF-8"?>
<!-- Scenario 5: an urban 4-way junction C with sidewalks and zebra crossings on every arm. The ego comes
     from the south on the major road and turns left (west) across oncoming traffic and the crossings. -->
<nodes>
    <node id="C" x="0.0" y="0.0" type="priority"/>
    <node id="N" x="0.0" y="120.0" type="dead_end"/>
    <node id="S" x="0.0" y="-120.0" type="dead_end"/>
    <node id="E" x="120.0" y="0.0" type="dead_end"/>
    <node id="W" x="-120.0" y="0.0" type="dead_end"/>
</nodes>
