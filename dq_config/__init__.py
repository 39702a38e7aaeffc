"""Config files: one TOML reader, one error mapping, one validator for every DQ config file
(collection recipes, training configs, study configs).

- :func:`read_toml` / :func:`parse_toml`: a file or text -> the parsed table and its text; a
  file that cannot be read, is not UTF-8 or is not TOML raises :class:`ConfigUnreadable`;
- :class:`Checker`: reads typed keys and builds dataclasses from tables, collecting every
  problem with its line (:func:`find_line`) instead of stopping at the first;
- :class:`ConfigProblems`: the one error for invalid content; its message is one
  ``file:line: key: message`` line per problem. Each config kind subclasses it (and
  :class:`ConfigUnreadable`) so callers can catch a kind.

It sits on the floor just above ``dq_errors`` and imports nothing else of the project, so every
package that reads a config can use it.
"""

from dq_config.checker import MISSING, Checker
from dq_config.positions import find_line, split_dotted
from dq_config.problems import ConfigProblems, ConfigUnreadable, Problem
from dq_config.toml import parse_toml, read_toml

__all__ = ["MISSING", "Checker", "ConfigProblems", "ConfigUnreadable", "Problem", "find_line", "parse_toml",
           "read_toml", "split_dotted"]
