"""MLflow pyfunc wrapper of a saved CTQ model ("models from code", no pickled objects).

MLflow logs this file as the model's code; the weights and coefficients travel as the
artifact ``surrogate``: the directory ``Surrogate.save`` writes (``model.json`` plus
array files). ``load_context`` reads that directory with ``surrogate.registry.load_model``,
so the served model is exactly the one ``hst train`` saved.

``predict`` takes a data frame with one column per design parameter of the model's
design space and returns the four CTQ columns. Parameters (``params=`` of
``mlflow.pyfunc`` ``predict``, or ``"params"`` of a serving request):

* ``return_std`` (bool): add ``<ctq>_std`` columns when the model gives uncertainty;
* ``extrapolate`` (bool): predict outside the trained box, with an ``extrapolated`` flag
  (otherwise such designs are refused with the parameter, value and allowed range).

The environment that loads it needs this package (``hst-surrogate``) installed, as
``mlflow models serve --env-manager local`` from the project's venv has.
"""
import mlflow
import pandas as pd
from mlflow.exceptions import INVALID_PARAMETER_VALUE, MlflowException
from mlflow.pyfunc import PythonModel

ARTIFACT = "surrogate"
"""Name of the artifact that holds the saved model directory."""


class SurrogatePyfunc(PythonModel):
    """Serve one saved ``surrogate`` model through the pyfunc interface."""

    def load_context(self, context):
        from surrogate.registry import load_model
        self.model = load_model(context.artifacts[ARTIFACT])

    def predict(self, context, model_input: pd.DataFrame, params: dict | None = None):
        params = params or {}
        # the pd.DataFrame hint asks MLflow for no type-hint schema; the logged signature
        # (inferred from the input example) is what MLflow enforces
        X = model_input if isinstance(model_input, pd.DataFrame) else pd.DataFrame(model_input)
        names = self.model.space_.names
        missing = [c for c in names if c not in X.columns]
        if missing:
            raise MlflowException(f"input lacks the design parameters {missing}; the model "
                                  f"takes {names}", error_code=INVALID_PARAMETER_VALUE)
        return_std = bool(params.get("return_std", False)) and self.model.supports_std
        try:
            return self.model.predict(X[names].astype(float), return_std=return_std,
                                      extrapolate=bool(params.get("extrapolate", False)))
        except ValueError as exc:
            # an MlflowException keeps its message in the serving response (a 400 that
            # names the parameter, value and range), where other errors are masked
            raise MlflowException(str(exc), error_code=INVALID_PARAMETER_VALUE) from None


mlflow.models.set_model(SurrogatePyfunc())
