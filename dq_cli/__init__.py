"""The ``dq`` command line (typer): one module per subcommand, wired in :mod:`dq_cli.main`."""

import dq_numerics.auto  # noqa: F401  (pins the kernels before numpy and torch load: see dq_numerics)
