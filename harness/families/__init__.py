"""Adversarial case families (docs/design.md section 4): seeded numpy generators + strategies.

``FAMILIES`` maps a name to a :class:`Family`; :func:`gen` is what the campaign runner calls::

    from harness.families import FAMILIES, gen
    from robustray import FLOAT32

    batch = gen("edge", {}, seed=0, batch_index=3, n_cases=10_000, prec=FLOAT32)
    batch.n_cases, batch.must_hit.mean()      # every shared-edge ray is a guaranteed hit
    FAMILIES["grazing"].strategy({"theta_min": 1e-9}, FLOAT32)   # for @given

A batch is reproducible from (family, params, seed, batch_index, n_cases, prec): the draws
come from a PCG64 generator seeded by a stable hash of the first four. Scene families return
a :class:`CaseBatch`, operand families an :class:`OperandBatch`.

Every builder is deterministic and vectorised over the batch. Geometry is rounded to the
working dtype once; where a family promises an exact property (a point exactly on an edge, a
ray exactly through a vertex, an exactly zero discriminant), it is built on an integer lattice
scaled by a power of two (:mod:`._lattice`), so the property holds in exact arithmetic and is
checked with integer arithmetic. Where a guarantee depends on rounding, ``must_hit`` is decided
by the exact predicates of :mod:`._exact`.

Each module declares its families (its ``FAMILIES``); this package only collects them:

- ``_triangles``: random, grazing, tiny, sliver, axis (one triangle per scene);
- ``_edge_vertex``: edge (two triangles sharing an edge), vertex (a fan around a vertex);
- ``_boundary``: outside, near_origin, near_tmax (just across a triangle's edges and
  vertices, its surface along the ray, and tmax);
- ``_boxes``: box_face, box_edge, box_corner (lattice boxes), box_graze (float boxes);
- ``_spheres``: sphere_tangent, sphere_far, sphere_random;
- ``meshes``: inside_mesh, heightfield (rays from inside closed meshes), and the icosphere;
- ``_special``: far (any of random, grazing, edge, vertex far away), spawned, nonfinite,
  degenerate;
- ``_operands``: interval_operands, rounding_chains, transforms, offset_points;
- ``extra``: arena_sequences, blocked_arrays (memory operands).

Below them: ``_spec`` (parameters, draws, seeding, :class:`Family`), ``_batch`` (the batch
records and :func:`concat`), ``_common`` (units, aimed rays, scene parts, shared
parameters), ``_lattice``, ``_rows`` (vector algebra on coordinate rows), ``_exact`` (exact
predicates) and ``domain`` (what a shrunk case must keep).
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

from robustray.errors import InvalidArgument
from robustray.precision import Precision

from . import (
    _boundary,
    _boxes,
    _edge_vertex,
    _operands,
    _special,
    _spheres,
    _triangles,
    extra,
    meshes,
)
from ._batch import CaseBatch, OperandBatch, array_from_json, array_to_json, concat
from ._spec import Draw, Family, Parameter, batch_rng

__all__ = [
    "FAMILIES",
    "CaseBatch",
    "Draw",
    "Family",
    "OperandBatch",
    "Parameter",
    "array_from_json",
    "array_to_json",
    "batch_rng",
    "batch_from_json",
    "concat",
    "gen",
    "get",
]

# Every module declares its own families; this is the one catalogue of them.
_MODULES = (
    _triangles,
    _edge_vertex,
    _boundary,
    _boxes,
    _spheres,
    meshes,
    _special,
    _operands,
    extra,
)


def _catalogue(modules) -> dict[str, Family]:
    out: dict[str, Family] = {}
    for module in modules:
        for fam in module.FAMILIES:
            if fam.name in out:
                raise AssertionError(f"family {fam.name!r} is declared twice")
            out[fam.name] = fam
    return out


FAMILIES: dict[str, Family] = _catalogue(_MODULES)


def get(name: str) -> Family:
    """The family called ``name``, or an error listing the known ones."""
    try:
        return FAMILIES[name]
    except (KeyError, TypeError):
        raise InvalidArgument(
            f"family={name!r} is not a known case family; known: {sorted(FAMILIES)}"
        ) from None


def gen(
    family: str,
    params: Mapping[str, Any] | None,
    seed: int,
    batch_index: int,
    n_cases: int,
    prec: Precision,
) -> CaseBatch | OperandBatch:
    """Batch ``batch_index`` of ``family`` for ``seed`` (what the campaign runner calls)."""
    return get(family).generate(params, seed, batch_index, n_cases, prec)


def batch_from_json(d: Mapping[str, Any] | str) -> CaseBatch | OperandBatch:
    """Read a batch written by ``to_json`` (either kind)."""
    import json

    if isinstance(d, str):
        d = json.loads(d)
    kind = d.get("type")
    if kind == "CaseBatch":
        return CaseBatch.from_json(d)
    if kind == "OperandBatch":
        return OperandBatch.from_json(d)
    raise InvalidArgument(f"type={kind!r}: expected 'CaseBatch' or 'OperandBatch'")
