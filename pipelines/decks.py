"""A stage's solver deck on disk: YAML with a header comment, validated by the solver's own
reader (:func:`myomesh.solver.load_deck`, every key and the mesh it names) before it takes its
final name, so a deck an experiment writes is one that loads."""

from __future__ import annotations

from pathlib import Path

import yaml

from myomesh.atomic import write_text


def write_deck(path: Path, deck: dict, header: str) -> Path:
    """Write ``deck`` (docs/deck.md) to ``path`` (its mesh file already written beside it,
    as the deck names it) with ``header`` as a comment line; raises the solver's error for
    a deck that does not load, leaving no ``path``."""
    from myomesh.solver import load_deck
    check = path.with_name(path.stem + ".check.yaml")
    write_text(check, f"# {header}\n" + yaml.safe_dump(deck, sort_keys=False,
                                                        default_flow_style=None, width=100))
    try:
        load_deck(check)
    except Exception:
        check.unlink()
        raise
    return check.replace(path)
