"""Reports regenerated from runs: ``plantlab report`` (:mod:`plantlab.report.build`)."""

from __future__ import annotations

from plantlab.report.build import build
from plantlab.report.sections import ReportError

__all__ = ["ReportError", "build"]
