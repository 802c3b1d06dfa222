"""The viewer's panels, one a file: each owns its widgets and talks only to the tab's session."""
