<?xml version="1.0" encoding="UTF-8"?>
<!-- The southbound left-turners pass without waiting (pass="true"): they keep clear only of vehicles already
     in their way, so none of them stands at a waiting point inside the junction beside the ego's path. -->
<connections>
    <connection from="N2C" to="C2E" fromLane="0" toLane="0" pass="true"/>
    <connection from="N2C" to="C2S" fromLane="0" toLane="0"/>
    <connection from="N2C" to="C2W" fromLane="0" toLane="0"/>
</connections>
