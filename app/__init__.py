"""The interfaces: command line, viewer, REST API, IK preview."""
