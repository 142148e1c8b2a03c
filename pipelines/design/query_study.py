"""The surrogate's answers as one library call each: typed options in, one answer out.

``query(QueryOptions(...))`` predicts one design (its values, or a design file's) or a grid
of designs read from a CSV or Parquet file; ``optimum(OptimumOptions(...))`` optimises a
CTQ on the surrogate and checks it on the full model, in rounds with infill on a models
directory (``infill.confirm_optimum``) or once (``queries.optimize``);
``sensitivity_study(SensitivityOptions(...))`` gives the Sobol indices of the design
parameters (``queries.sensitivity``). ``hst query``, ``hst optimize`` and ``hst
sensitivity`` parse their flags into these options and print the answer; a notebook calls
the same. Options out of their range raise ``options.OptionError`` in these words.
"""
from __future__ import annotations

import os
from dataclasses import dataclass, field

import pandas as pd

from pipelines.jobs.options import OptionError, count_in_range


# --- a point or a grid --------------------------------------------------------------------
@dataclass
class QueryOptions:
    """What a query asks.

    Parameters
    ----------
    model : str
        ``champion``, ``@ALIAS``, a registry version, ``models:/...`` or a model directory.
    tracking_uri : str, optional
        The MLflow store of the registry.
    values : dict
        Design-parameter values of one design (numbers or text); the others nominal.
    design : highfid.Params, optional
        One whole design (a design file's); ``values`` are then left out.
    grid : str, optional
        A ``.csv`` or ``.parquet`` file of designs, one a row.
    extrapolate : bool
        Predict outside the trained space too (rows flagged).
    """

    model: str = "champion"
    tracking_uri: str | None = None
    values: dict = field(default_factory=dict)
    design: object | None = None
    grid: str | None = None
    extrapolate: bool = False

    def check(self) -> None:
        """The options that do not go together.

        Raises
        ------
        OptionError
        """
        if self.grid and self.values:
            raise OptionError("give either {values} NAME=VALUE ... or {grid} FILE, not both",
                              "values", "grid")
        if self.grid and self.design is not None:
            raise OptionError("give either {design} FILE or {grid} FILE, not both",
                              "design", "grid")


@dataclass
class QueryAnswer:
    """A query's answer: ``point`` (``queries.point``'s dict) for one design, ``table``
    (``queries.grid``'s frame) for a grid; ``model`` is the model's label."""

    model: str
    point: dict | None = None
    table: pd.DataFrame | None = None


def read_grid(path: str) -> pd.DataFrame:
    """The designs of a grid file (``.parquet``, else CSV).

    Raises
    ------
    OptionError
        No such file, or not a table.
    """
    if not os.path.isfile(path):
        raise OptionError(f"{{grid}} {path!r}: no such file", "grid")
    try:
        return pd.read_parquet(path) if path.endswith(".parquet") else pd.read_csv(path)
    except (UnicodeDecodeError, pd.errors.ParserError, pd.errors.EmptyDataError,
            OSError) as exc:
        raise OptionError(f"{{grid}} {path}: not a table of designs "
                          f"({type(exc).__name__}: {str(exc).splitlines()[0][:120]})",
                          "grid") from None


def query(opts: QueryOptions) -> QueryAnswer:
    """The CTQs of one design or of a grid of designs on the model ``opts`` names.

    Parameters
    ----------
    opts : QueryOptions

    Returns
    -------
    QueryAnswer

    Raises
    ------
    OptionError
        Options that do not go together, a grid that cannot be read or predicted.
    ValueError
        An unknown parameter or a value outside the trained range (named).
    """
    from pipelines.design.queries import grid, load, point, values_of_design
    opts.check()
    designs = read_grid(opts.grid) if opts.grid else None
    lm = load(opts.model, opts.tracking_uri)
    if designs is not None:
        try:
            return QueryAnswer(lm.label, table=grid(lm, designs, extrapolate=opts.extrapolate))
        except ValueError as exc:
            raise OptionError(f"{{grid}} {opts.grid}: {exc}", "grid") from None
    values = (values_of_design(lm, opts.design) if opts.design is not None
              else opts.values)
    return QueryAnswer(lm.label, point=point(lm, values, extrapolate=opts.extrapolate))


# --- an optimum -------------------------------------------------------------------------
MAXITER = (1, 100_000)
ROUNDS_MAX = 20


@dataclass
class OptimumOptions:
    """What an optimisation asks.

    Parameters
    ----------
    objective : str
        The CTQ to minimise (``maximize``: to maximise).
    maximize : bool
    constraints : list
        ``"CTQ<=VALUE"`` strings or ``(ctq, op, value)``.
    fixed : dict
        Design parameters held at a value.
    model : str
        As ``QueryOptions.model``; a models directory (``hst train``) optimises in rounds.
    tracking_uri : str, optional
    verify : bool
        Check the optimum on the full model.
    seed : int
    maxiter : int
        Differential-evolution generations (1 to 100000).
    rounds : int, optional
        With a models directory and ``verify``: rounds of optimise, check, infill and
        refit (1 to 20; default ``infill.ROUNDS``; 1: check only).
    """

    objective: str
    maximize: bool = False
    constraints: list = field(default_factory=list)
    fixed: dict = field(default_factory=dict)
    model: str = "champion"
    tracking_uri: str | None = None
    verify: bool = True
    seed: int = 0
    maxiter: int = 150
    rounds: int | None = None

    def check(self) -> None:
        """The options' ranges.

        Raises
        ------
        OptionError
        """
        if not MAXITER[0] <= self.maxiter <= MAXITER[1]:
            raise OptionError(f"{{maxiter}} = {self.maxiter} is out of range: [{MAXITER[0]}, "
                              f"{MAXITER[1]}] generations", "maxiter")
        if self.rounds is not None:
            count_in_range("rounds", self.rounds, 1, ROUNDS_MAX, "")


@dataclass
class OptimumAnswer:
    """An optimisation's answer: ``result`` (``queries.optimize``'s dict) of the last
    round; with rounds, ``rounds`` (``infill.Round``), the models directory and its data
    set; ``confirmed`` whether the full model confirmed the last round's optimum."""

    result: dict
    rounds: list = field(default_factory=list)
    models_dir: str | None = None
    dataset: str | None = None

    @property
    def confirmed(self) -> bool:
        return bool(self.rounds) and self.rounds[-1].confirmed


def optimum(opts: OptimumOptions, on_round=None, say=None) -> OptimumAnswer:
    """Optimise ``opts.objective`` on the surrogate and check the optimum on the full
    model: in rounds with infill and refits on a models directory, else once.

    Parameters
    ----------
    opts : OptimumOptions
    on_round : callable, optional
        Called with each ``infill.Round`` as it ends.
    say : callable, optional
        Called with a line before the rounds start (what they will change).

    Returns
    -------
    OptimumAnswer

    Raises
    ------
    OptionError
        An option out of range; rounds asked for on a model that cannot be refitted.
    ValueError
        A bad constraint, objective or fixed value (named).
    """

    from pipelines.design.infill import ROUNDS, confirm_optimum, models_dir_of
    from pipelines.tracking.model_dir import read_split
    from pipelines.design.queries import load, optimize, parse_constraint
    opts.check()
    cons = [parse_constraint(c) if isinstance(c, str) else c for c in opts.constraints]
    rounds = opts.rounds or ROUNDS
    mdir = models_dir_of(opts.model)
    if mdir is not None and opts.verify and rounds > 1:
        dataset = read_split(mdir)["dataset"]
        if say is not None:
            say(f"{rounds} rounds at most on the models directory {mdir}: where the full "
                f"model disagrees, the optimum and 3 designs around it are labelled into "
                f"its data set {dataset} (an infill batch) and every model of {mdir} is "
                "refitted")
        out = confirm_optimum(mdir, opts.objective, maximize=opts.maximize,
                              constraints=cons, fixed=opts.fixed, rounds=rounds,
                              seed=opts.seed, maxiter=opts.maxiter, on_round=on_round)
        return OptimumAnswer(out[-1].result, out, mdir, dataset)
    if opts.rounds is not None and opts.rounds > 1:
        raise OptionError(f"{{rounds}} = {opts.rounds} needs {{model}} DIR, a models "
                          "directory written by `hst train` (its data set takes the infill "
                          f"designs), and the full-model check; {{model}} is {opts.model!r}",
                          "rounds", "model")
    lm = load(opts.model, opts.tracking_uri)
    return OptimumAnswer(optimize(lm, opts.objective, maximize=opts.maximize,
                                  constraints=cons, fixed=opts.fixed, verify=opts.verify,
                                  seed=opts.seed, maxiter=opts.maxiter))


# --- sensitivity ------------------------------------------------------------------------
@dataclass
class SensitivityOptions:
    """What a sensitivity ranking asks: the model, ``n`` base samples (a power of two
    >= 8), the seed, the CTQs (default all) and a bar chart's path (None: none)."""

    model: str = "champion"
    tracking_uri: str | None = None
    n: int = 512
    seed: int = 0
    ctqs: list | None = None
    plot: str | None = None

    def check(self) -> None:
        """``n``'s value.

        Raises
        ------
        OptionError
        """
        if self.n < 8 or self.n & (self.n - 1):
            raise OptionError(f"{{n}} = {self.n} must be a power of two >= 8 (the Sobol' "
                              "sequence's base sample size)", "n")


def sensitivity_study(opts: SensitivityOptions) -> tuple[str, pd.DataFrame]:
    """(the model's label, ``queries.sensitivity``'s table of Sobol indices).

    Raises
    ------
    OptionError
        ``n`` not a power of two >= 8.
    ValueError
        An unknown CTQ (named).
    """
    from pipelines.design.queries import load, sensitivity
    opts.check()
    lm = load(opts.model, opts.tracking_uri)
    return lm.label, sensitivity(lm, n=opts.n, seed=opts.seed, ctqs=opts.ctqs,
                                 plot=opts.plot)
