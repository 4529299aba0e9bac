"""Scenario files: one TOML file that says everything a ``plantlab simulate`` run needs and
reproduces it bit for bit (:mod:`plantlab.scenarios.file`)."""

from plantlab.scenarios.file import ScenarioError, dumps, load, resolve, run, save, summary

__all__ = ["ScenarioError", "dumps", "load", "resolve", "run", "save", "summary"]
