"""Sub-commands of ``ilc-pin``: each module has ``HELP``, ``add_arguments`` and ``run``."""
