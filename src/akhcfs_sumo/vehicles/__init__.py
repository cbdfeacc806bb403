"""Vehicle physics shared by SUMO and the lookahead: SUMO's IDM step, the AV lag of Eq. (22), the platoon model."""
