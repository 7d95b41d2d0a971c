"""The attitude filter (docs/PAPER.md §2, §4, §5) as pure JAX functions.

Parameters (:class:`FilterParams`, learnable) and structure (:class:`FilterConfig`, static);
the step's parts (:mod:`.propagate`, :mod:`.correct`, :mod:`.alignment`) composed by
:func:`step`; one driver (:func:`scan`) with reducers; :func:`run` for whole recordings.
"""

from acs_jax.filter.alignment import align_quat, align_rpy, coarse_alignment
from acs_jax.filter.config import FilterConfig
from acs_jax.filter.inputs import Inputs, stack_inputs, to_inputs
from acs_jax.filter.params import FILTER_SPECS, FilterParams
from acs_jax.filter.run import run, run_batch, scan_filter
from acs_jax.filter.scan import MetricSums, Outputs, Quaternions, Reference, Sums, scan
from acs_jax.filter.state import Output, State, flat_fields, init
from acs_jax.filter.step import step

__all__ = [
    "FilterParams", "FilterConfig", "FILTER_SPECS", "State", "Output", "Inputs", "init", "step", "scan", "run",
    "run_batch", "scan_filter", "to_inputs", "stack_inputs", "align_quat", "align_rpy", "coarse_alignment",
    "Outputs", "Quaternions", "MetricSums", "Reference", "Sums", "flat_fields",
]
