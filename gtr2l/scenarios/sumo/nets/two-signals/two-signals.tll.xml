<?xml version="1.0" encoding="UTF-8"?>
<!-- Fixed-time programs (66 s cycle): the arterial gets 40 s of green, the side roads 20 s; 3 s of yellow each.
     Link order per junction: north side road, east arterial, south side road, west arterial (the last link
     of each approach is its permissive left turn, "g"). The backend starts each at a seed-chosen phase. -->
<tlLogics>
    <tlLogic id="J1" type="static" programID="0" offset="0">
        <phase duration="40" state="rrrrGGGGgrrrrGGGGg"/>
        <phase duration="3"  state="rrrryyyyyrrrryyyyy"/>
        <phase duration="20" state="GGGgrrrrrGGGgrrrrr"/>
        <phase duration="3"  state="yyyyrrrrryyyyrrrrr"/>
    </tlLogic>
    <tlLogic id="J2" type="static" programID="0" offset="0">
        <phase duration="40" state="rrrrGGGGgrrrrGGGGg"/>
        <phase duration="3"  state="rrrryyyyyrrrryyyyy"/>
        <phase duration="20" state="GGGgrrrrrGGGgrrrrr"/>
        <phase duration="3"  state="yyyyrrrrryyyyrrrrr"/>
    </tlLogic>
</tlLogics>
