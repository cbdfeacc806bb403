<?xml version="1.0" encoding="UTF-8"?>
<!-- sumo-gui view: vehicles coloured by their type colour (leader blue, human white, AV red), dark background so
     the white human cars stand out. Every vehicle shows its name (f2_A = second follower, autonomous) and, above
     it, its speed: the vehicle parameter "speed" that akhcfs_sumo.sim.cosim.SumoPlatoon.show_overlay writes each
     step (vehicleText). The simulation time "t = 12.3 s" is the type of the POI "sim_time" that show_overlay keeps
     at the upper left of the view (poiType). Text sizes are in pixels (constantSize), so they stay readable at
     any zoom. -->
<viewsettings>
    <scheme name="akhcfs">
        <opengl dither="0" fps="0" drawBoundaries="0" forceDrawPositionSelection="0" forceDrawRectangleSelection="0"/>
        <background backgroundColor="30,30,30" showGrid="0" gridXSize="100.00" gridYSize="100.00"/>
        <edges laneEdgeMode="0" scaleMode="0" laneShowBorders="1" showLinkDecals="0" showRails="1" hideConnectors="0"/>
        <vehicles vehicleMode="0" vehicleQuality="2" showBlinker="1" vehicleSize.minSize="1" vehicleSize.exaggeration="1" vehicleSize.constantSize="0"
                  vehicleName_show="1" vehicleName_size="12.00" vehicleName_color="255,255,0" vehicleName_bgColor="0,0,0" vehicleName_constantSize="0"
                  vehicleText_show="1" vehicleText_size="14.00" vehicleText_color="0,255,255" vehicleText_bgColor="0,0,0" vehicleText_constantSize="0"
                  vehicleTextParam="speed"/>
        <pois poiSize.minSize="0" poiSize.exaggeration="1" poiSize.constantSize="0" poiDetail="16"
              poiName_show="0" poiType_show="1" poiType_size="24.00" poiType_color="255,255,255" poiType_constantSize="0"/>
    </scheme>
</viewsettings>
