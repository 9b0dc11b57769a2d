"""Falsification by search (issue 20; docs/experiments.md "Falsification by search").

``synsimplex campaign SPEC --search METHOD`` searches a campaign spec's random values (ranges,
choices, boundary section: :mod:`.space`) for the draws of least robustness (:mod:`.robustness`:
the requirement always(gap > 0) and sound coverage (:mod:`.soundness`), in metres, negative for a
collision or an unsound trust), with CMA-ES, TPE, Latin-hypercube
batches or the campaign's own uniform draws (:mod:`.methods`), batch by batch on the campaign's
executors, resumable in the campaign's record file (:mod:`.driver`); :mod:`.summary` writes the
robustness found and the convergence plot.
"""

from synsimplex.experiments.search.driver import SearchResult, SearchSettings, run_search, search_digest
from synsimplex.experiments.search.methods import METHODS
from synsimplex.experiments.search.space import Dimension, SearchError, UnitRng, search_space

__all__ = ["METHODS", "Dimension", "SearchError", "SearchResult", "SearchSettings", "UnitRng", "run_search",
           "search_digest", "search_space"]
