"""The ``dq`` command line (typer): one module per subcommand, wired in :mod:`dq_cli.main`."""
