<?xml version="1.0" encoding="UTF-8"?>
<!-- Urban roads: one lane per direction, 50 km/h; the ego's road (priority 3) is the major road at J1 and J2.
     Roundabout: one lane, counter-clockwise. Ramp: 70 km/h. Highway: westbound only, 90 km/h, two lanes plus
     a 250 m acceleration lane (M-M2) that ends in a merge (see composite.con.xml). -->
<edges>
    <edge id="A2J1" from="A" to="J1" priority="3" numLanes="1" speed="13.89"/>
    <edge id="J12A" from="J1" to="A" priority="3" numLanes="1" speed="13.89"/>
    <edge id="J12RW" from="J1" to="RW" priority="3" numLanes="1" speed="13.89"/>
    <edge id="RW2J1" from="RW" to="J1" priority="3" numLanes="1" speed="13.89"/>
    <edge id="RE2J2" from="RE" to="J2" priority="3" numLanes="1" speed="13.89"/>
    <edge id="J22RE" from="J2" to="RE" priority="3" numLanes="1" speed="13.89"/>
    <edge id="J22J3" from="J2" to="J3" priority="3" numLanes="1" speed="13.89"/>
    <edge id="J32J2" from="J3" to="J2" priority="3" numLanes="1" speed="13.89"/>
    <edge id="J1N2J1" from="J1N" to="J1" priority="2" numLanes="1" speed="13.89"/>
    <edge id="J12J1N" from="J1" to="J1N" priority="2" numLanes="1" speed="13.89"/>
    <edge id="J1S2J1" from="J1S" to="J1" priority="2" numLanes="1" speed="13.89"/>
    <edge id="J12J1S" from="J1" to="J1S" priority="2" numLanes="1" speed="13.89"/>
    <edge id="J2N2J2" from="J2N" to="J2" priority="2" numLanes="1" speed="13.89"/>
    <edge id="J22J2N" from="J2" to="J2N" priority="2" numLanes="1" speed="13.89"/>
    <edge id="J2S2J2" from="J2S" to="J2" priority="2" numLanes="1" speed="13.89"/>
    <edge id="J22J2S" from="J2" to="J2S" priority="2" numLanes="1" speed="13.89"/>
    <edge id="J3N2J3" from="J3N" to="J3" priority="2" numLanes="1" speed="13.89"/>
    <edge id="J32J3N" from="J3" to="J3N" priority="2" numLanes="1" speed="13.89"/>
    <edge id="J3E2J3" from="J3E" to="J3" priority="2" numLanes="1" speed="13.89"/>
    <edge id="J32J3E" from="J3" to="J3E" priority="2" numLanes="1" speed="13.89"/>
    <edge id="RNN2RN" from="RNN" to="RN" priority="2" numLanes="1" speed="13.89"/>
    <edge id="RN2RNN" from="RN" to="RNN" priority="2" numLanes="1" speed="13.89"/>
    <edge id="RSS2RS" from="RSS" to="RS" priority="2" numLanes="1" speed="13.89"/>
    <edge id="RS2RSS" from="RS" to="RSS" priority="2" numLanes="1" speed="13.89"/>
    <edge id="RW2RS" from="RW" to="RS" priority="4" numLanes="1" speed="13.89" shape="220.00,0.00 221.02,-7.76 224.02,-15.00 228.79,-21.21 235.00,-25.98 242.24,-28.98 250.00,-30.00"/>
    <edge id="RS2RE" from="RS" to="RE" priority="4" numLanes="1" speed="13.89" shape="250.00,-30.00 257.76,-28.98 265.00,-25.98 271.21,-21.21 275.98,-15.00 278.98,-7.76 280.00,-0.00"/>
    <edge id="RE2RN" from="RE" to="RN" priority="4" numLanes="1" speed="13.89" shape="280.00,0.00 278.98,7.76 275.98,15.00 271.21,21.21 265.00,25.98 257.76,28.98 250.00,30.00"/>
    <edge id="RN2RW" from="RN" to="RW" priority="4" numLanes="1" speed="13.89" shape="250.00,30.00 242.24,28.98 235.00,25.98 228.79,21.21 224.02,15.00 221.02,7.76 220.00,0.00"/>
    <edge id="J32K" from="J3" to="K" priority="2" numLanes="1" speed="13.89"/>
    <edge id="K2M" from="K" to="M" priority="2" numLanes="1" speed="19.44" shape="750.00,-250.00 747.02,-279.24 738.21,-307.25 723.97,-332.84 704.93,-354.93 681.95,-372.64 656.02,-385.26 628.31,-392.31 600.00,-393.60"/>
    <edge id="HE2M" from="HE" to="M" priority="4" numLanes="2" speed="25.00"/>
    <edge id="M2M2" from="M" to="M2" priority="4" numLanes="3" speed="25.00"/>
    <edge id="M22HW" from="M2" to="HW" priority="4" numLanes="2" speed="25.00"/>
    <roundabout nodes="RW RS RE RN" edges="RW2RS RS2RE RE2RN RN2RW"/>
</edges>
