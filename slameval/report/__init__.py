"""The report layer: the HTML page of everything a folder of results holds (slameval.report.page), built
from slameval.report.blocks' tables and embedded figures. It reads what the runs and the grids wrote and
nothing below imports it.
"""

from slameval.report.page import REPORT_FILE, ReportConfig, report_html, write_report

__all__ = ["REPORT_FILE", "ReportConfig", "report_html", "write_report"]
