"""Starting values computed from the observations: resections of theodolite-camera stations from their lines
of sight to known points (:mod:`theograph.starting.station`, :mod:`theograph.starting.bearings`)."""
