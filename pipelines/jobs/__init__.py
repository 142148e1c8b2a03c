"""The jobs: configuration (``config``), train, evaluate and report (``training``,
``evaluation``, ``stages``), the spot check, the adaptive rule, pipeline files."""
