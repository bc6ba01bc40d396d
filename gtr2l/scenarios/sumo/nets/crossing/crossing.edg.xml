<?xml version="1.0" encoding="UTF-8"?>
<!-- Minor north-south road: two lanes per direction (priority 2). Major east-west road: three lanes per
     direction (priority 3). -->
<edges>
    <edge id="S2C" from="S" to="C" priority="2" numLanes="2" speed="13.89"/>
    <edge id="C2S" from="C" to="S" priority="2" numLanes="2" speed="13.89"/>
    <edge id="N2C" from="N" to="C" priority="2" numLanes="2" speed="13.89"/>
    <edge id="C2N" from="C" to="N" priority="2" numLanes="2" speed="13.89"/>
    <edge id="E2C" from="E" to="C" priority="3" numLanes="3" speed="13.89"/>
    <edge id="C2E" from="C" to="E" priority="3" numLanes="3" speed="13.89"/>
    <edge id="W2C" from="W" to="C" priority="3" numLanes="3" speed="13.89"/>
    <edge id="C2W" from="C" to="W" priority="3" numLanes="3" speed="13.89"/>
</edges>
