"""The ``poisoned`` family: ``random`` cases with ray 0 of each batch given origin x =
``raises_on_one_ray.POISON`` (a point of the ray's own line, so the case stays a valid random
ray), for the target that raises on it."""

from __future__ import annotations

from dataclasses import replace

from harness.campaign import register_family
from harness.families import CaseBatch, gen

POISON = 0.3125


def poisoned_gen(family, params, seed, batch_index, n_cases, prec):
    b = gen("random", params, seed, batch_index, n_cases, prec)
    origins = b.origins.copy()
    origins[0, 0, 0] = prec.type(POISON)
    return replace(b, family="poisoned", origins=origins)


register_family("poisoned", poisoned_gen, CaseBatch.from_json)
