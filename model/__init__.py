"""The LGrasp6D grasp model and everything it stands on: format I/O, geometry, metrics."""
