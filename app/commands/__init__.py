"""The command line's subcommands, one module each (``app/commands/<name>.py``: ``add_arguments`` and ``run``); :mod:`app.cli` lists them."""
