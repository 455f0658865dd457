"""The ``aefmu`` command line: the parser, dispatch and error handling
(:mod:`~master.cli.main`), the option parsing that names a bad value by the option as typed
(:mod:`~master.cli.arguments`), the options ``run`` and ``ramp`` share
(:mod:`~master.cli.coupled`), and one module per command: ``build``, ``modes``, ``run``,
``ramp``, ``flutter``, ``study``."""
