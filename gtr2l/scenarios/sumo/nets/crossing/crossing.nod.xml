<?xml version="1.0" encoding="UTF-8"?>
<!-- Scenario 2: an unsignalised 4-way junction C on a three-lane major road (east-west). The ego comes from
     the south (minor road) and drives straight through to the north, against left-turners from the north
     and the lateral flows. -->
<nodes>
    <node id="C" x="0.0" y="0.0" type="priority"/>
    <node id="N" x="0.0" y="150.0" type="dead_end"/>
    <node id="S" x="0.0" y="-150.0" type="dead_end"/>
    <node id="E" x="160.0" y="0.0" type="dead_end"/>
    <node id="W" x="-160.0" y="0.0" type="dead_end"/>
</nodes>
