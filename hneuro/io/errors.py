"""The one error type for bad user input.

Every problem with a configuration file, a model or a command-line argument is raised as a
:class:`ConfigError` that names the file, the key and the problem. The CLI turns it into one line
on stderr and exit status 2, with no traceback.
"""

from __future__ import annotations

from pathlib import Path


class ConfigError(ValueError):
    """Bad user input: ``file``, dotted ``key`` and a human-readable ``problem``."""

    def __init__(self, file: str | Path | None, key: str | None, problem: str):
        self.file = str(file) if file is not None else None
        self.key = key
        self.problem = problem
        where = self.file or "command line"  # no file: an argument
        super().__init__(f"{where}: {key}: {problem}" if key else f"{where}: {problem}")

    def __reduce__(self):
        # what a worker process (a campaign's, Dask's) sends back must rebuild as it was raised
        return (type(self), (self.file, self.key, self.problem))
