"""``myomesh demo --out DIR``: the human-arm experiment on the synthetic phantom, end to end."""

from __future__ import annotations

import time

NAME = "demo"
HELP = ("phantom arm -> segmentation -> mesh -> elbow torque-angle experiment (the default) "
        "-> HTML report")


def add_arguments(parser) -> None:
    parser.add_argument("--out", default="out/demo", help="output folder (default out/demo)")
    parser.add_argument("--config", help="study config YAML overriding the defaults")
    parser.add_argument("--force", action="store_true", help="rerun every stage")


def run(args) -> int:
    from rich.console import Console
    from myomesh.pipelines.config import load_config
    from myomesh.pipelines.context import PHANTOM
    from myomesh.pipelines.stages import run_pipeline
    from myomesh.atomic import output_folder
    output_folder(args.out)
    console = Console(stderr=True)
    console.rule("myomesh demo: the elbow torque-angle experiment (Stojanovic & Kojic, 3.2)")
    start = time.time()
    summary = run_pipeline(PHANTOM, args.out, load_config(args.config), force=args.force,
                           console=console)
    headline = summary.records["report"]["summary"].get("headline", "done")
    console.print(f"{headline}; {time.time() - start:.0f} s in total")
    print(f"report: {summary.report_html}")
    return 0
