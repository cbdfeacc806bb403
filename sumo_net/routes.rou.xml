<?xml version="1.0" encoding="UTF-8"?>
<!-- The single route; vehicles are added at run time by the co-simulation (akhcfs_sumo.sim.cosim). -->
<routes xmlns:xsi="http://www.w3.org/2001/XMLSchema-instance" xsi:noNamespaceSchemaLocation="http://sumo.dlr.de/xsd/routes_file.xsd">
    <route id="platoon_route" edges="road"/>
</routes>
