"""Named random streams: each part of a replan draws from a stream of its own.

A replan gets one generator (the mission hands replan ``k`` the ``k``-th child of its
``plan`` stream, :func:`~ipp_opt.planning.online.mission_streams`).  Its parts — the
sampled gains, the optimiser, the acceptance rule (and the objective when the caller
gives it no generator) — do not share that generator in call order: each derives its
own with :func:`part_rng` from the replan generator's *seed sequence* and the part's
name.  The derivation draws nothing and ignores the generator's state, so a part that
draws more or less leaves every other part's draws unchanged, and a new part name never
shifts the existing ones.

The names the planner uses are :data:`PARTS`.  A part of your own takes a name of its
own: ``part_rng(context.rng, "my-part")``.
"""

from __future__ import annotations

import zlib

import numpy as np

__all__ = ["PARTS", "TAG", "part_rng"]

TAG = 0x70617274
"""The spawn-key word that marks a part stream (ASCII "part"): a part's key is the
parent's spawn key, then ``TAG``, then the name's CRC-32, so it is no child
(``SeedSequence.spawn`` numbers children 0, 1, 2, ...) of the parent at any depth a
mission reaches."""

PARTS = ("gain", "optimiser", "acceptance", "objective")
"""The part names :meth:`~ipp_opt.planning.planner.Formulation.plan` draws under:
``gain`` (the sampled-gain simulation scoring candidates), ``optimiser``
(``OptimisationProblem.rng``), ``acceptance`` (the rule's fresh draws) and
``objective`` (the objective's draws, only when ``plan`` gets no ``objective_rng``)."""


def part_rng(rng: np.random.Generator, name: str, *, label: str = "rng") -> np.random.Generator:
    """The generator of part ``name`` of the replan whose generator is ``rng``.

    A fresh PCG64 generator seeded by ``SeedSequence(entropy, spawn_key=(*key, TAG,
    crc32(name)), pool_size)`` from ``rng``'s seed sequence: nothing is drawn from
    ``rng`` and its state does not matter.  The same ``rng`` (or any generator made from
    the same seed sequence) and ``name`` give the same stream, every call; different
    names give independent streams.  ``label`` names ``rng`` in the error.

    Raises ``ValueError`` when ``rng`` is not a ``numpy.random.Generator`` made from a
    ``SeedSequence`` (e.g. ``numpy.random.default_rng(seed)`` or a spawned child), or
    ``name`` is not a non-empty string.
    """
    if not isinstance(name, str) or not name:
        raise ValueError(f"name must be a non-empty string, got {name!r}")
    seq = getattr(getattr(rng, "bit_generator", None), "seed_seq", None)
    if not isinstance(rng, np.random.Generator) or not isinstance(seq, np.random.SeedSequence):
        raise ValueError(
            f"{label} must be a numpy.random.Generator made from a SeedSequence (e.g. "
            f"numpy.random.default_rng(seed)) to derive the {name!r} stream, got {rng!r}"
        )
    key = (*seq.spawn_key, TAG, zlib.crc32(name.encode("utf-8")))
    child = np.random.SeedSequence(seq.entropy, spawn_key=key, pool_size=seq.pool_size)
    return np.random.default_rng(child)
