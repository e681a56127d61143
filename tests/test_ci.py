"""CI runs what the README tells a user to run: its test command verbatim, then its slow checks."""

from __future__ import annotations

import re
from pathlib import Path

import tomllib

ROOT = Path(__file__).resolve().parents[1]


def test_ci_runs_the_readme_test_commands():
    readme = (ROOT / "README.md").read_text()
    ci = (ROOT / ".ci" / "run").read_text()
    m = re.search(r"^# 2\. install and run the full test suite\n(.+)$", readme, re.M)
    assert m, "the README's quick start has no test command"
    command = m.group(1).strip()
    assert command in ci.splitlines(), f"CI does not run the README's test command verbatim: {command}"
    assert "`python -m pytest -q -m slow`" in readme and "python -m pytest -q -m slow" in ci.splitlines()
    assert ci.index(command) < ci.index("python -m pytest -q -m slow")  # the fast suite first


def test_test_extra_has_what_the_default_suite_runs():
    """The default suite runs rl-zoo3 train and enjoy (rl_zoo3.enjoy needs requests, which
    rl_zoo3 does not declare): both in the extra CI installs, and requests in `rlzoo`."""
    extras = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]["optional-dependencies"]
    names = lambda reqs: {re.split(r"[<>=!~\[ ;]", r, maxsplit=1)[0].lower().replace("_", "-") for r in reqs}  # noqa: E731
    assert {"rl-zoo3", "requests", "pytest", "hypothesis"} <= names(extras["test"])
    assert {"rl-zoo3", "requests"} <= names(extras["rlzoo"])
