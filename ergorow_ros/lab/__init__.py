"""Lab data in and out: C3D import, OpenSim export, per-sample CSV (issue 12).

* :mod:`~ergorow_ros.lab.c3d_mapping`: the mapping file (markers of each segment, analog
  channels of the forces, units and axes of the lab);
* :mod:`~ergorow_ros.lab.c3d_import`: a C3D file (``ezc3d``) to an input bag;
* :mod:`~ergorow_ros.lab.bag_results`: per-sample results of any bag, processed in memory;
* :mod:`~ergorow_ros.lab.opensim_model`, :mod:`~ergorow_ros.lab.opensim_export`: an OpenSim
  model, coordinates, external loads and an inverse-dynamics setup, written as XML and
  text (OpenSim itself is only a test dependency);
* :mod:`~ergorow_ros.lab.csv_export`: per-sample results as CSV;
* :mod:`~ergorow_ros.lab.commands`: the ``import-c3d``, ``export-opensim`` and ``export-csv``
  subcommands.
"""
