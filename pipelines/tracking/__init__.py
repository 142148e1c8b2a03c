"""MLflow: where runs go and what they log (``store``, ``log``), the model registry and
its champion alias (``registry``), the served pyfunc model (``pyfunc``, ``serve``)."""
