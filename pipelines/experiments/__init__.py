"""The experiment plugins that ship with myomesh: ``elbow`` and ``isometric``. The interface
they implement and the registry that finds them are :mod:`myomesh.pipelines.experiment`."""
