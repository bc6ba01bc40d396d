<?xml version="1.0" encoding="UTF-8"?>
<!-- One lane per direction (as FNI-RL's flows). North-south (priority 3, the ego's road) is the major road:
     the oncoming southbound flow never yields to the ego's left turn; the east-west flows (priority 2) yield
     at their stop lines, outside the ego's swept path. -->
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
