"""The quality-metrics article's quality pipeline: four sequential gates (:mod:`.gates`), thresholds per target
algorithm with sim-scale calibration (:mod:`.presets`), gate 4's success classifier
(:mod:`.classifier`), the pipeline over a file (:mod:`.pipeline`), the human review queue
(:mod:`.review`) and the curation study's architecture-aware advice (:mod:`.advice`).

>>> from dq_quality import PipelineOptions, load_preset, run_pipeline            # doctest: +SKIP
>>> result = run_pipeline("datasets/square_mh.hdf5", PipelineOptions(load_preset("bc")))  # doctest: +SKIP
>>> result.gate_counts()["smoothness"]["rejected"]                                 # doctest: +SKIP
"""

import dq_numerics.auto  # noqa: F401  (pins the kernels before numpy and torch load: see dq_numerics)

from dq_quality.gates import GATES, Finding
from dq_quality.pipeline import PipelineOptions, PipelineResult, run_pipeline, scan
from dq_quality.presets import (
           ALGORITHMS,
           Thresholds,
           calibrate,
           load_preset,
           load_sim_preset,
           load_thresholds,
)

__all__ = [
           "ALGORITHMS",
           "GATES",
           "Finding",
           "PipelineOptions",
           "PipelineResult",
           "Thresholds",
           "calibrate",
           "load_preset",
           "load_sim_preset",
           "load_thresholds",
           "run_pipeline",
           "scan",
]
