"""``myomesh experiments``: the installed experiment plugins (entry-point group
``myomesh.experiments``, docs/experiments.md)."""

from __future__ import annotations

from myomesh.errors import MyomeshError

NAME = "experiments"
HELP = "list the installed experiments (the model, solve and report stages of 'run')"


def add_arguments(parser) -> None:
    pass


def run(args) -> int:
    from myomesh.pipelines.experiment import DEFAULT, PHANTOM_DEFAULT, available, load_experiment
    for name, value in available().items():
        default = {DEFAULT: " (default)", PHANTOM_DEFAULT: " (default for the phantom)"}.get(
            name, "")
        try:
            print(f"{name}{default}: {load_experiment(name)[0].summary}  [{value}]")
        except MyomeshError as exc:
            print(f"{name}{default}: {exc}")
    return 0
