<?xml version="1.0" encoding="UTF-8"?>
<!-- Scenario 1: an unsignalised 4-way junction C. East-west is the major road; the ego comes from the
     south (minor road) and turns left (west), yielding to oncoming (north) and lateral (east/west) traffic. -->
<nodes>
    <node id="C" x="0.0" y="0.0" type="priority"/>
    <node id="N" x="0.0" y="150.0" type="dead_end"/>
    <node id="S" x="0.0" y="-150.0" type="dead_end"/>
    <node id="E" x="150.0" y="0.0" type="dead_end"/>
    <node id="W" x="-150.0" y="0.0" type="dead_end"/>
</nodes>
