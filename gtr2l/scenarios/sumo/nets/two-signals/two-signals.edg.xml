<?xml version="1.0" encoding="UTF-8"?>
<!-- The arterial has three lanes per direction (it carries up to 0.8 veh/s per approach through red phases),
     the side roads two; 50 km/h everywhere. -->
<edges>
    <edge id="W2J1" from="W" to="J1" priority="3" numLanes="3" speed="13.89"/>
    <edge id="J12W" from="J1" to="W" priority="3" numLanes="3" speed="13.89"/>
    <edge id="J1J2" from="J1" to="J2" priority="3" numLanes="3" speed="13.89"/>
    <edge id="J2J1" from="J2" to="J1" priority="3" numLanes="3" speed="13.89"/>
    <edge id="J22E" from="J2" to="E" priority="3" numLanes="3" speed="13.89"/>
    <edge id="E2J2" from="E" to="J2" priority="3" numLanes="3" speed="13.89"/>
    <edge id="N12J1" from="N1" to="J1" priority="2" numLanes="2" speed="13.89"/>
    <edge id="J12N1" from="J1" to="N1" priority="2" numLanes="2" speed="13.89"/>
    <edge id="S12J1" from="S1" to="J1" priority="2" numLanes="2" speed="13.89"/>
    <edge id="J12S1" from="J1" to="S1" priority="2" numLanes="2" speed="13.89"/>
    <edge id="N22J2" from="N2" to="J2" priority="2" numLanes="2" speed="13.89"/>
    <edge id="J22N2" from="J2" to="N2" priority="2" numLanes="2" speed="13.89"/>
    <edge id="S22J2" from="S2" to="J2" priority="2" numLanes="2" speed="13.89"/>
    <edge id="J22S2" from="J2" to="S2" priority="2" numLanes="2" speed="13.89"/>
</edges>
