"""HTML reports of run directories (`rmib report DIR`)."""

from .build import build_report

__all__ = ["build_report"]
