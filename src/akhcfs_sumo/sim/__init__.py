"""The libsumo coupling (:mod:`~akhcfs_sumo.sim.cosim`, the only module that imports libsumo) and the run loop."""
