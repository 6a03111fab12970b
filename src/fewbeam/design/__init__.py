"""Which few beams?  A search over sonar layouts on paired maps (issue 15).

``spec``    the design spec: the search space over layouts, the scenario, the objectives;
``search``  NSGA-II (Optuna) over layouts, resumable, on the campaign runner's executors;
``report``  the front re-evaluated on fresh maps, ``DIR/report.md`` and its figures.
"""

from .spec import DesignSpec, load_design

__all__ = ["DesignSpec", "load_design"]
