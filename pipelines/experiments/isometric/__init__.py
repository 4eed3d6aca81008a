"""The isometric experiment: every muscle of a label table held at both ends at its imaged
length and activated to the maximum; per muscle its volume, fibre length, pennation, PCSA,
predicted maximal isometric force and the force the model reaches over the activation ramp.
The experiment for any label map of one's own (docs/your_own_data.md).

Modules: ``config`` (its config section), ``meshing`` (the meshing config from the label
table), ``model`` (the model stage: the deck), ``solve`` (the solve stage: forces), ``report``
(its report sections).
"""

from __future__ import annotations

from myomesh.pipelines.experiment import Experiment, ReportSection
from myomesh.pipelines.experiments.isometric import config, meshing


# The stage hooks import their modules on first use (as the elbow's).
def _model(ctx) -> dict:
    from myomesh.pipelines.experiments.isometric.model import model_stage
    return model_stage(ctx)


def _solve(ctx) -> dict:
    from myomesh.pipelines.experiments.isometric.solve import solve_stage
    return solve_stage(ctx)


def _report(ctx) -> ReportSection:
    from myomesh.pipelines.experiments.isometric.report import report
    return report(ctx)


EXPERIMENT = Experiment(
    name="isometric",
    summary="every muscle of the label table held at its imaged length and fully activated: "
            "forces, PCSA, fibre lengths",
    configure=config.configure,
    mesh_config=meshing.mesh_config,
    mesh_parameters=config.mesh_parameters,
    model=_model,
    solve=_solve,
    report=_report,
    template=config.TEMPLATE,
)
