<?xml version="1.0" encoding="UTF-8"?>
<!-- One lane per direction. North-south (priority 3, the ego's road) is the major road; the east-west flows
     (priority 2) yield at their stop lines. The southbound left turn onto C2E is a priority pass
     (crossing.con.xml): the left-turners cross the ego's path without waiting inside the junction. -->
<edges>
    <edge id="S2C" from="S" to="C" priority="3" numLanes="1" speed="13.89"/>
    <edge id="C2S" from="C" to="S" priority="3" numLanes="1" speed="13.89"/>
    <edge id="N2C" from="N" to="C" priority="3" numLanes="1" speed="13.89"/>
    <edge id="C2N" from="C" to="N" priority="3" numLanes="1" speed="13.89"/>
    <edge id="E2C" from="E" to="C" priority="2" numLanes="1" speed="13.89"/>
    <edge id="C2E" from="C" to="E" priority="2" numLanes="1" speed="13.89"/>
    <edge id="W2C" from="W" to="C" priority="2" numLanes="1" speed="13.89"/>
    <edge id="C2W" from="C" to="W" priority="2" numLanes="1" speed="13.89"/>
</edges>
