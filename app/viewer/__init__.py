"""The viser web viewer: ``lgrasp6d-viewer DATASET_DIR`` (see :mod:`app.viewer.main`)."""
