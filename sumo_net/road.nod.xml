<?xml version="1.0" encoding="UTF-8"?>
<!-- Single straight road for the platoon: 3000 m between two dead-end nodes. -->
<nodes xmlns:xsi="http://www.w3.org/2001/XMLSchema-instance" xsi:noNamespaceSchemaLocation="http://sumo.dlr.de/xsd/nodes_file.xsd">
    <node id="start" x="0.00" y="0.00" type="priority"/>
    <node id="end" x="3000.00" y="0.00" type="priority"/>
</nodes>
