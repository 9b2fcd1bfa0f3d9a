"""What the metric registry says about a metric key, handed to the analysis as data (zoo.metrics.FACTS) so that
the analysis imports no metric code. The defaults know nothing: no chance reference, stochastic, lower is better."""
from __future__ import annotations

import dataclasses
from collections.abc import Callable

from zoo.analysis.chance import Chance


@dataclasses.dataclass(frozen=True)
class MetricFacts:
    chance_of: Callable[[str], Chance | None] = lambda key: None
    is_deterministic: Callable[[str], bool] = lambda key: False
    higher_is_better: Callable[[str], bool] = lambda key: False


NO_FACTS = MetricFacts()
