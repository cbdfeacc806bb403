<?xml version="1.0" encoding="UTF-8"?>
<!-- sumo-gui view: vehicles coloured by their type colour (leader blue, human white, AV red), names shown,
     dark background so the white human cars stand out. -->
<viewsettings>
    <scheme name="akhcfs">
        <opengl dither="0" fps="0" drawBoundaries="0" forceDrawPositionSelection="0" forceDrawRectangleSelection="0"/>
        <background backgroundColor="30,30,30" showGrid="0" gridXSize="100.00" gridYSize="100.00"/>
        <edges laneEdgeMode="0" scaleMode="0" laneShowBorders="1" showLinkDecals="0" showRails="1" hideConnectors="0"/>
        <vehicles vehicleMode="0" vehicleQuality="2" showBlinker="1" vehicleSize.minSize="1" vehicleSize.exaggeration="1" vehicleSize.constantSize="0"
                  vehicleName_show="1" vehicleName_size="9.00" vehicleName_color="255,255,0" vehicleName_constantSize="0"/>
    </scheme>
</viewsettings>
