<?xml version="1.0" encoding="UTF-8"?>
<!-- One lane, 3000 m. The lane speed limit (50 m/s) is above every recorded speed and above the human
     drivers' desired speed, so IDM's v0 = min(maxSpeed, laneSpeed * speedFactor) = the vType maxSpeed (39.48 m/s). -->
<edges xmlns:xsi="http://www.w3.org/2001/XMLSchema-instance" xsi:noNamespaceSchemaLocation="http://sumo.dlr.de/xsd/edges_file.xsd">
    <edge id="road" from="start" to="end" numLanes="1" speed="50.00" priority="1"/>
</edges>
