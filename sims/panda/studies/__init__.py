"""The studies of the paper's Panda claims, one module per study: each holds its run, its
claims and its figure, and exports them as one :class:`~.base.Study` named ``STUDY``.

:data:`STUDIES` is the one registry ``fgai panda <study>`` and ``fgai reproduce``'s report
read: name -> :class:`Study`, in the report's order. A new study is a module with a
``STUDY`` and one line in :data:`_MODULES`.

>>> from factorgraph_ai.sims.panda.studies import STUDIES
>>> list(STUDIES)
['feedforward', 'disturbance', 'aic-tuning', 'integral', 'initial-conditions', 'observability', 'jerk']
"""

from __future__ import annotations

from . import aic_tuning, disturbance, feedforward, initial_conditions, integral, jerk, observability
from .base import Study

__all__ = ["Study", "STUDIES"]

_MODULES = (feedforward, disturbance, aic_tuning, integral, initial_conditions, observability, jerk)

#: name -> Study, in the report's order.
STUDIES: dict[str, Study] = {m.STUDY.name: m.STUDY for m in _MODULES}
