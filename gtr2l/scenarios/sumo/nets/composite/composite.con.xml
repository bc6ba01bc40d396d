<?xml version="1.0" encoding="UTF-8"?>
<!-- The on-ramp joins the highway as an acceleration lane (lane 0 of M2M2); at M2 that lane ends and merges into
     the right lane of the two-lane highway, yielding to it. -->
<connections>
    <connection from="K2M" to="M2M2" fromLane="0" toLane="0"/>
    <connection from="HE2M" to="M2M2" fromLane="0" toLane="1"/>
    <connection from="HE2M" to="M2M2" fromLane="1" toLane="2"/>
    <connection from="M2M2" to="M22HW" fromLane="0" toLane="0"/>
    <connection from="M2M2" to="M22HW" fromLane="1" toLane="0"/>
    <connection from="M2M2" to="M22HW" fromLane="2" toLane="1"/>
</connections>
