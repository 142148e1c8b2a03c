"""Scheduled jobs (generate, train, evaluate, report) and the ``hst`` command line."""
