"""akhcfs-sumo: a SUMO co-simulation of the AK-HCFS hybrid car-following strategy (TD3 + CACC)."""

__version__ = "0.1.0"
