"""Dataset reports: ``report.json`` (versioned schema, every metric and gate result) and a
self-contained ``report.html`` (figures embedded, no network).

>>> from dq_report import ReportOptions, build_report, write_report   # doctest: +SKIP
>>> from dq_quality.presets import load_preset                        # doctest: +SKIP
>>> rep = build_report("datasets/square_mh.hdf5", ReportOptions(load_preset("diffusion")), Path("out"))  # doctest: +SKIP
>>> write_report(rep, Path("out"))                                    # doctest: +SKIP
"""

import dq_numerics.auto  # noqa: F401  (pins the kernels before numpy and torch load: see dq_numerics)

from dq_report.build import REPORT_SCHEMA, Report, ReportOptions, build_report
from dq_report.html import render_html, write_report

__all__ = ["REPORT_SCHEMA", "Report", "ReportOptions", "build_report", "render_html", "write_report"]
