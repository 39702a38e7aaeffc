"""The study harness: the curation study's experiment grid as a file and one command.

A study config (TOML, :mod:`dq_study.config`) declares datasets, conditions built from views,
architectures with training configs, training seeds and evaluation episodes. Every
(condition, architecture, seed) cell is trained and evaluated by a :class:`~dq_study.cells.CellRunner`,
cached by content (:mod:`dq_study.grid`), and summarised in the study's tables and figures
(:mod:`dq_study.analysis`, :mod:`dq_study.html`). ``dq study CONFIG.toml`` runs it all.
"""

import dq_numerics.auto  # noqa: F401  (pins the kernels before numpy and torch load: see dq_numerics)

from dq_study.config import StudyConfig, StudyConfigError, load_config

__all__ = ["StudyConfig", "StudyConfigError", "load_config"]
