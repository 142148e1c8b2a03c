"""The options of the jobs and design studies, checked in one place and named in the
library's words.

A job or study (``config.main_job_config``, ``tolerance.study``, ``robust_study``,
``query_study``, ``sweep``) takes typed options; a value out of its range raises ``OptionError``, whose message names the option as the
library calls it (``sobol_n = 100 must be a power of two >= 64``). The command line maps
the names to its flags (``OptionError.worded``: ``--sobol-n = 100 ...``), the explorer and
a notebook read them as they are. The checks of one kind (a count in a range, a share in
(0, 1)) are written once here.
"""
from __future__ import annotations

import math
import re

from highfid.specs import ParameterError


class OptionError(ParameterError):
    """A study's option with a value out of its range, or options that do not go together:
    the library's ``highfid.specs.ParameterError`` for messages that name several options.

    Parameters
    ----------
    text : str
        The message; each option it names is written ``{name}`` (e.g. ``"{n} = 5 is out
        of range: at least 2 units"``), other braces are left as they are.
    *names : str
        The options the message names (``"n"``), in the library's words.
    """

    def __init__(self, text: str, *names: str):
        self.text, self.names = text, names
        ValueError.__init__(self, self.worded({}))
        self.parameter, self.detail = (names[0] if names else ""), self.worded({})

    def named(self, name: str) -> str:
        """The message with the first option it names called ``name``."""
        return self.worded({self.parameter: name})

    def worded(self, words: dict[str, str]) -> str:
        """The message with each option named by ``words`` (an option missing there keeps
        its library name): the command line passes its flags.

        Parameters
        ----------
        words : dict
            Option name to the word that names it (``{"sobol_n": "--sobol-n"}``).

        Returns
        -------
        str
        """
        return re.sub(r"\{(\w+)\}", lambda m: words.get(m[1], m[1]) if m[1] in self.names
                      else m[0], self.text)


def count_in_range(name: str, value: int, lo: int, hi: int | None, what: str) -> int:
    """``value`` of the count option ``name``, checked to lie in [``lo``, ``hi``].

    Parameters
    ----------
    name : str
        The option's name.
    value : int
    lo, hi : int
        The allowed range (``hi`` None: no upper end).
    what : str
        What is counted, or the range as the message says it (``"1 to 10"`` is written
        when ``what`` is empty).

    Returns
    -------
    int

    Raises
    ------
    OptionError
        Outside the range.
    """
    if not lo <= value <= (math.inf if hi is None else hi):
        span = f"at least {lo}" if hi is None else f"{lo} to {hi}"
        raise OptionError(f"{{{name}}} = {value} is out of range: {span}"
                          + (f" {what}" if what else ""), name)
    return value


def share_option(name: str, value: float) -> float:
    """``value`` of the share option ``name`` (a target), checked to lie in (0, 1).

    Raises
    ------
    OptionError
        Outside (0, 1) or not a number.
    """
    if not 0.0 < value < 1.0:
        raise OptionError(f"{{{name}}} = {value!r} is out of range: a share in (0, 1), "
                          "e.g. 0.01 for 1 %", name)
    return float(value)
