""":class:`~akhcfs_sumo.vehicles.platoon.BatchArrays` for the batched controllers that import it from here.

The array form of the platoon state lives beside ``PlatoonState`` in :mod:`akhcfs_sumo.vehicles.platoon`.
"""

from akhcfs_sumo.vehicles.platoon import BatchArrays as BatchArrays
