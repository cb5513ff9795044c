"""The theodolite-camera instrument model: plain numpy, never imports gtsam."""

from theograph.model.instrument import (  # noqa: F401
    Projection,
    Sighting,
    camera_pose,
    corrected_readings,
    project,
    readings_for_pixel,
    readings_for_sighting,
    sight,
    station_angles,
    world_from_station,
    world_from_telescope,
)
from theograph.model.parameters import (  # noqa: F401
    CAMERA_NAMES,
    CAMERA_PARAMETERS,
    MOUNT_NAMES,
    MOUNT_PARAMETERS,
    STATION_NAMES,
    STATION_PARAMETERS,
    Fixed,
    Free,
    ParameterSet,
    Prior,
    camera_parameters,
    camera_specs,
    mount_parameters,
    station_parameters,
)
