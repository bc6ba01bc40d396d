<?xml version="1.0" encoding="UTF-8"?>
<!-- Scenario 2: an unsignalised 4-way junction C. The ego comes from the south and drives straight through to
     the north, across the path of left-turners from the north and the two lateral east-west flows. -->
<nodes>
    <node id="C" x="0.0" y="0.0" type="priority"/>
    <node id="N" x="0.0" y="150.0" type="dead_end"/>
    <node id="S" x="0.0" y="-150.0" type="dead_end"/>
    <node id="E" x="150.0" y="0.0" type="dead_end"/>
    <node id="W" x="-150.0" y="0.0" type="dead_end"/>
</nodes>
