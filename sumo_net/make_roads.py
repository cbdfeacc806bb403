"""Write the batch network's sources: 64 copies of road.nod.xml / road.edg.xml's road, and one route per road.

``make net`` runs this, then netconvert on ``roads.netccfg`` (akhcfs_sumo.sim.batch steps one platoon per road).
Usage: ``python make_roads.py [OUT_DIR]`` (default: this folder).
"""

from __future__ import annotations

import sys
from pathlib import Path

ROADS = 64
"""roads in the batch network (akhcfs_sumo.sim.batch.MAX_SLOTS)"""
SPACING = 20.0
"""lateral distance between neighbouring roads [m] (only for drawing: roads are not connected)"""

HEADER = '<?xml version="1.0" encoding="UTF-8"?>\n'
XSD = 'xmlns:xsi="http://www.w3.org/2001/XMLSchema-instance" xsi:noNamespaceSchemaLocation="http://sumo.dlr.de/xsd/'


def write(out: Path) -> None:
    """Write roads.nod.xml, roads.edg.xml and roads.rou.xml into ``out``."""
    nod = [HEADER + "<!-- The batch network: 64 independent copies of road.nod.xml's 3000 m road, 20 m apart, one "
           "platoon per road\n     (akhcfs_sumo.sim.batch). Vehicles on different roads never interact. -->\n"
           f'<nodes {XSD}nodes_file.xsd">']
    edg = [HEADER + "<!-- The batch network's roads: each exactly like road.edg.xml (one lane, 3000 m, 50 m/s). -->\n"
           f'<edges {XSD}edges_file.xsd">']
    rou = [HEADER + "<!-- One route per road of the batch network; vehicles are added at run time "
           "(akhcfs_sumo.sim.batch). -->\n"
           f'<routes {XSD}routes_file.xsd">']
    for i in range(ROADS):
        y = -SPACING * (i + 1)
        nod.append(f'    <node id="start{i}" x="0.00" y="{y:.2f}" type="priority"/>')
        nod.append(f'    <node id="end{i}" x="3000.00" y="{y:.2f}" type="priority"/>')
        edg.append(f'    <edge id="road{i}" from="start{i}" to="end{i}" numLanes="1" speed="50.00" priority="1"/>')
        rou.append(f'    <route id="route{i}" edges="road{i}"/>')
    (out / "roads.nod.xml").write_text("\n".join([*nod, "</nodes>"]) + "\n")
    (out / "roads.edg.xml").write_text("\n".join([*edg, "</edges>"]) + "\n")
    (out / "roads.rou.xml").write_text("\n".join([*rou, "</routes>"]) + "\n")


if __name__ == "__main__":
    write(Path(sys.argv[1]) if len(sys.argv) > 1 else Path(__file__).resolve().parent)
