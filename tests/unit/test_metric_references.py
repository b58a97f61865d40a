"""Each metric's worst-case reference names the case that holds the metric's maximum.

A metric records the flat index of its largest value; when its values are a subset of the
cases, several per case, or oracle questions, that index names the case only if the property
passes the case of each value (``Metric.of(values, rows=...)``) or records none
(``per_case=False``). Checked the way a reader of summary.json would use it: the named case,
taken out of its batch and checked alone, has the same maximum (a case's readings do not
depend on the batch around it, docs/design.md section 5).
"""

from __future__ import annotations

import numpy as np
import pytest

from harness.families import gen
from harness.properties import REGISTRY, load_catalogue
from harness.targets import load_target
from robustray.precision import FLOAT32, FLOAT64

load_catalogue()
# The catalogue's own properties (test plugins registered in the same process are not).
PROPERTIES = sorted(
    pid
    for pid, p in REGISTRY.items()
    if type(p).__module__.startswith("harness.properties.")
    and p.level in ("reference", "intersector")
    and p.families
)


@pytest.mark.parametrize("prop_id", PROPERTIES)
def test_a_metrics_worst_case_holds_its_maximum(prop_id):
    prop = REGISTRY[prop_id]
    target = load_target("robustray")
    for prec in (FLOAT32, FLOAT64):
        if prec.name not in prop.precisions:
            continue
        for family in prop.families:
            batch = gen(family, {}, 1, 0, 120, prec)
            named: dict[int, list[tuple[str, float]]] = {}
            for name, m in prop.check(batch, target).metrics.items():
                if m.worst is None or m.max is None or not np.isfinite(m.max):
                    continue
                assert int(m.worst) < batch.n_cases, (family, prec.name, name, m.worst)
                named.setdefault(int(m.worst), []).append((name, m.max))
            for i, claims in named.items():  # each named case checked alone once
                alone = prop.check(batch.take([i]), target).metrics
                for name, best in claims:
                    got = alone[name].max if name in alone else None
                    assert got == best, (family, prec.name, name, i, best, got)
