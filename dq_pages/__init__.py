"""Self-contained HTML pages: the skeleton, the shared stylesheet, escaping, matplotlib figures
embedded as base64 PNG, and the atomic write (:mod:`dq_pages.page`).

The dataset report (``dq_report``) and the study (``dq_study``) build their pages with it. It is
a package of its own because the two sit on the same floor and neither may import the other;
it imports only the dataset layer (for the atomic write), so any package above it may use it.
"""

import dq_numerics.auto  # noqa: F401  (pins the kernels before numpy and torch load: see dq_numerics)

from dq_pages.page import BASE_CSS, document, escape, figure_png, img, write_html

__all__ = ["BASE_CSS", "document", "escape", "figure_png", "img", "write_html"]
