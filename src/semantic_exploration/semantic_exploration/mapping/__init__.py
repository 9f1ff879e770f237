"""Differentiable mapping: floor confidence -> bird-view grid -> AEM/BEM -> egocentric crops -> int8 codes.

* :mod:`.grid` the allocentric odom-frame map layout (and its border rule),
* :mod:`.projection` P(F_t), the planar-floor projection of the floor confidence image,
* :mod:`.depth_free_space` the free space a depth camera sees (the depth+LSTM baselines' maps),
* :mod:`.maps` the AEM/BEM state and its per-step update,
* :mod:`.crops` the policy's egocentric multi-scale crops,
* :mod:`.occupancy` the OccupancyGrid encodings shared by training and the ROS nodes.
"""

from semantic_exploration.mapping.crops import egocentric_crops
from semantic_exploration.mapping.depth_free_space import DepthFreeSpaceProjector
from semantic_exploration.mapping.maps import MapState, init_maps, reset_maps, update_maps
from semantic_exploration.mapping.occupancy import (
    crop_grid_geometry,
    crop_to_grid_rows,
    decode_aem_code,
    decode_bem,
    encode_aem,
    encode_bem,
    map_origin_xy,
    policy_input,
)
from semantic_exploration.mapping.projection import FloorProjector, ProjectedFrame

__all__ = [
    "DepthFreeSpaceProjector",
    "FloorProjector",
    "MapState",
    "ProjectedFrame",
    "crop_grid_geometry",
    "crop_to_grid_rows",
    "decode_aem_code",
    "decode_bem",
    "egocentric_crops",
    "encode_aem",
    "encode_bem",
    "init_maps",
    "map_origin_xy",
    "policy_input",
    "reset_maps",
    "update_maps",
]
