"""Interactive, self-contained HTML reports of runs (see :mod:`laksa_ocp.report.page`)."""

from .page import render_page, report_data, report_folder, summary_rows, summary_warnings, write_report

__all__ = ["render_page", "report_data", "report_folder", "summary_rows", "summary_warnings", "write_report"]
