"""The ``hst`` command line: the parser (``main``) and one module per command.

No other layer parses arguments: the commands build the typed configuration of
``pipelines.jobs`` and call it.
"""
