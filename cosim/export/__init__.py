"""Exports of a scenario for other tools: one fused FMU (:mod:`cosim.export.fused`) or an
SSP 1.0 package (:mod:`cosim.export.ssp`)."""

from .common import EXPORT_TOOL, ExportError
from .fused import build_fused

__all__ = ["EXPORT_TOOL", "ExportError", "build_fused"]
