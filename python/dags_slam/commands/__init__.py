"""Subcommands of the ``dags-slam`` CLI, one module each (see ``dags_slam.cli``)."""
