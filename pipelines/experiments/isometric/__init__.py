"""The isometric experiment: every muscle of a label table held at both ends at its imaged
length and activated to the maximum; per muscle its volume, fibre length, pennation, PCSA,
predicted maximal isometric force and the force the model reaches over the activation ramp.
The experiment for any label map of one's own (docs/your_own_data.md).

Modules: ``config`` (its config section), ``meshing`` (the meshing config from the label
table), ``model`` (the model stage: the deck), ``solve`` (the solve stage: forces), ``report``
(its report sections).
"""

from __future__ import annotations

from myomesh.pipelines.experiment import Experiment, hook
from myomesh.pipelines.experiments.isometric import config, meshing

PACKAGE = "myomesh.pipelines.experiments.isometric"

EXPERIMENT = Experiment(
    name="isometric",
    summary="every muscle of the label table held at its imaged length and fully activated: "
            "forces, PCSA, fibre lengths",
    configure=config.configure,
    mesh_config=meshing.mesh_config,
    mesh_parameters=config.mesh_parameters,
    model=hook(f"{PACKAGE}.model:model_stage"),
    solve=hook(f"{PACKAGE}.solve:solve_stage"),
    report=hook(f"{PACKAGE}.report:report"),
    template=config.TEMPLATE,
)
