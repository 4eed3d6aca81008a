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

from myomesh.pipelines.experiment import Experiment, hook
from myomesh.pipelines.experiments.elbow import config, meshing

PACKAGE = "myomesh.pipelines.experiments.elbow"

EXPERIMENT = Experiment(
    name="elbow",
    summary="elbow flexion torque against elbow angle, biceps 3-D or 1-D (Stojanovic & Kojic "
            "3.2)",
    configure=config.configure,
    mesh_config=meshing.mesh_config,
    mesh_parameters=config.mesh_parameters,
    landmarks=meshing.required_landmarks,
    model=hook(f"{PACKAGE}.arm:model_stage"),
    solve=hook(f"{PACKAGE}.torque:solve_stage"),
    report=hook(f"{PACKAGE}.report:report"),
    template=config.TEMPLATE,
)
