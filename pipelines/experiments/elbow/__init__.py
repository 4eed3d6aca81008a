"""The elbow torque-angle experiment of Stojanovic & Kojic, section 3.2 (Figs. 5-7): the arm
(humerus, radius, ulna, biceps) flexed 0 -> 135 deg while the biceps activates, then returned
to 25 deg at full activation; the flexion torque against the elbow angle, compared with
experiment.

Modules: ``config`` (its config section), ``meshing`` (the arm's meshing config),
``architecture`` (the 3-D biceps' fusiform fleshy part), ``arm`` (the model stage: the solver
deck), ``torque`` (the solve stage: the torque-angle table), ``reference`` and ``data/`` (the
experimental curves), ``report`` (its report sections). docs/validation.md records what it
gives and why.
"""

from __future__ import annotations

from myomesh.pipelines.experiment import Experiment, ReportSection
from myomesh.pipelines.experiments.elbow import config, meshing


# The stage hooks import their modules on first use: listing or configuring the experiment
# stays as light as its config module.
def _model(ctx) -> dict:
    from myomesh.pipelines.experiments.elbow.arm import model_stage
    return model_stage(ctx)


def _solve(ctx) -> dict:
    from myomesh.pipelines.experiments.elbow.torque import solve_stage
    return solve_stage(ctx)


def _report(ctx) -> ReportSection:
    from myomesh.pipelines.experiments.elbow.report import report
    return report(ctx)


EXPERIMENT = Experiment(
    name="elbow",
    summary="elbow flexion torque against elbow angle, biceps 3-D or 1-D (Stojanovic & Kojic "
            "3.2)",
    configure=config.configure,
    mesh_config=meshing.mesh_config,
    mesh_parameters=config.mesh_parameters,
    landmarks=meshing.required_landmarks,
    model=_model,
    solve=_solve,
    report=_report,
    template=config.TEMPLATE,
)
