<?xml version="1.0" encoding="UTF-8"?>
<!-- North-south is the major road (priority 3), east-west the minor one; two lanes per direction, 50 km/h.
     netconvert adds the sidewalks and the crossings (options sidewalks.guess and crossings.guess). -->
<edges>
    <edge id="S2C" from="S" to="C" priority="3" numLanes="2" speed="13.89"/>
    <edge id="C2S" from="C" to="S" priority="3" numLanes="2" speed="13.89"/>
    <edge id="N2C" from="N" to="C" priority="3" numLanes="2" speed="13.89"/>
    <edge id="C2N" from="C" to="N" priority="3" numLanes="2" speed="13.89"/>
    <edge id="E2C" from="E" to="C" priority="2" numLanes="2" speed="13.89"/>
    <edge id="C2E" from="C" to="E" priority="2" numLanes="2" speed="13.89"/>
    <edge id="W2C" from="W" to="C" priority="2" numLanes="2" speed="13.89"/>
    <edge id="C2W" from="C" to="W" priority="2" numLanes="2" speed="13.89"/>
</edges>
