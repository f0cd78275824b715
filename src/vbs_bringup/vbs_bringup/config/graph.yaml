# What the graph sets differently from the nodes' own defaults (the defaults, units and
# ranges are the nodes' tables, <pkg>/nodes/<node>_params.py), in the ROS 2 params-file
# format (what `--params-file` takes). The launcher adds the time mode, the run's file paths
# and command-line overrides, checks every value against the nodes' tables, and writes the
# merged file into the run folder (runs/<run>/params.yaml).
/**/recorder:
  ros__parameters:
    include_hidden: true           # also record action feedback/status topics
