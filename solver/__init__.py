"""Nonlinear finite-element solver with the extended multi-fibre Hill muscle law.

The public API (decks: docs/deck.md; elements and materials: docs/solver.md)::

    from myomesh.solver import load_deck, read_frames, solve
    model = load_deck("deck.yaml")        # Model; model.curves["activation"](t) by name
    result = solve(model, "out/")         # Result: times, reactions, truss forces per increment
    frames = read_frames("out/")          # [Frame]: displacement and element fields per frame

- :func:`load_deck`, :func:`write_deck` (:mod:`solver.deck`): a deck file to a
  :class:`Model`; a deck mapping to a file that loads.
- :class:`Model`, :class:`SolverOptions`: build a model in Python (:mod:`solver.model`).
- :func:`solve`, :class:`Result` (:mod:`solver.solve`): march the steps, write the results.
- :func:`read_frames`, :class:`Frame` (:mod:`solver.results`): the written frames read back.
- :func:`material_names`, :func:`make_material`, :func:`register`
  (:mod:`solver.materials.registry`): the materials a deck can name.

Each name loads its module on first use, so ``import myomesh.solver`` loads no solver module
(the numba kernels load when a solve assembles).
"""

from myomesh.lazy import lazy_package

__all__ = lazy_package(__name__, {
    "load_deck": "myomesh.solver.deck",
    "write_deck": "myomesh.solver.deck",
    "Model": "myomesh.solver.model",
    "SolverOptions": "myomesh.solver.definitions",
    "solve": "myomesh.solver.solve",
    "Result": "myomesh.solver.solve",
    "read_frames": "myomesh.solver.results",
    "Frame": "myomesh.solver.results",
    "material_names": "myomesh.solver.materials.registry",
    "make_material": "myomesh.solver.materials.registry",
    "register": "myomesh.solver.materials.registry",
})
