"""The REST service for robots and scripts: ``lgrasp6d serve`` (also started beside the viewer)."""
