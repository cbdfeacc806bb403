<?xml version="1.0" encoding="UTF-8"?>
<!-- Vehicle types of the platoon. Every vehicle has the same length L = 5.0 m (docs/paper_readings.md, R3).
     sigma=0, speedFactor=1 and speedDev=0 on every type keep the run deterministic. -->
<additional xmlns:xsi="http://www.w3.org/2001/XMLSchema-instance" xsi:noNamespaceSchemaLocation="http://sumo.dlr.de/xsd/additional_file.xsd">
    <!-- Platoon head: replays a recorded NGSIM leader through setSpeed with speed mode 0 (its model is never used). -->
    <vType id="leader" vClass="passenger" length="5.0" minGap="1.08" width="1.8" maxSpeed="50.0"
           accel="10.0" decel="10.0" emergencyDecel="10.0" sigma="0" speedFactor="1" speedDev="0"
           carFollowModel="IDM" color="0,90,255" guiShape="passenger/sedan"/>
    <!-- Human driver: SUMO's own IDM with the paper's Table 1 (accel a_max, decel b, minGap d_0, tau T, maxSpeed v_desire, delta 4). -->
    <vType id="human" vClass="passenger" length="5.0" minGap="1.08" width="1.8" maxSpeed="39.48"
           accel="3.79" decel="3.5" emergencyDecel="9.0" tau="1.22" delta="4" sigma="0" speedFactor="1" speedDev="0"
           carFollowModel="IDM" color="235,235,235" guiShape="passenger"/>
    <!-- Autonomous vehicle: speed set every step by the Python controller through the lag of Eq. (22) (speed mode 0). -->
    <vType id="av" vClass="passenger" length="5.0" minGap="1.08" width="1.8" maxSpeed="50.0"
           accel="3.0" decel="3.0" emergencyDecel="9.0" sigma="0" speedFactor="1" speedDev="0"
           carFollowModel="IDM" color="230,30,30" guiShape="passenger/hatchback"/>
    <!-- Benchmark floor only: an AV left to SUMO's own CACC model (no Python decision per step). -->
    <vType id="av_sumo" vClass="passenger" length="5.0" minGap="1.08" width="1.8" maxSpeed="50.0"
           accel="3.0" decel="3.0" emergencyDecel="9.0" sigma="0" speedFactor="1" speedDev="0" tau="0.6"
           carFollowModel="CACC" color="255,140,0" guiShape="passenger/hatchback"/>
</additional>
