"""``myomesh run [INPUT] --out OUT [--labels LABELS]``: the cached pipeline from an image (and
the user's own label map, or the label map alone) to the experiment's report."""

from __future__ import annotations

NAME = "run"
HELP = "run the cached pipeline (ingest ... report) on an image, a DICOM folder or 'phantom'"


def add_arguments(parser) -> None:
    from myomesh.pipelines.config import STAGES
    parser.add_argument("input", nargs="?",
                        help="image file (NIfTI/NRRD/MHA), DICOM folder, or 'phantom'; may be "
                             "left out when --labels is given")
    parser.add_argument("--out", required=True, help="output folder (stages, manifest, report)")
    parser.add_argument("--config", help="study config YAML (docs/config.md); default: built-in")
    parser.add_argument("--labels", help="your own label map (NIfTI, NRRD, Slicer .seg.nrrd) to "
                        "mesh instead of segmenting (input.labels)")
    parser.add_argument("--table", help="its label table: YAML labels: [{id, name, role}] or "
                        "ITK-SNAP (input.label_table); default: Slicer segment names or "
                        "<stem>.labels.yaml beside the map")
    parser.add_argument("--force", action="store_true", help="rerun every stage")
    parser.add_argument("--from", dest="from_stage", choices=STAGES, metavar="STAGE",
                        help=f"rerun from this stage on ({', '.join(STAGES)})")
    parser.add_argument("--until", dest="until_stage", choices=STAGES, metavar="STAGE",
                        help="stop after this stage")
    parser.add_argument("--dry-run", action="store_true",
                        help="only say which stages would run and which are cached")


def run(args) -> int:
    from rich.console import Console
    from myomesh.pipelines.config import load_config
    from myomesh.pipelines.stages import run_pipeline
    from myomesh.atomic import output_folder
    output_folder(args.out)
    console = Console(stderr=True)
    cfg = load_config(args.config, source=args.input, labels=args.labels,
                      label_table=args.table)
    summary = run_pipeline(args.input, args.out, cfg, force=args.force,
                           from_stage=args.from_stage, until_stage=args.until_stage,
                           console=console, dry_run=args.dry_run)
    if args.dry_run:
        for name, status in summary.status.items():
            print(f"{name}: {status}")
        return 0
    ran = ", ".join(summary.ran) or "none (all cached)"
    console.print(f"stages run: {ran}; {summary.seconds:.1f} s")
    if "report" in summary.records:
        headline = summary.records["report"]["summary"].get("headline")
        if headline:
            console.print(headline)
        print(f"report: {summary.report_html}")
    else:
        print(f"stopped after {list(summary.records)[-1]}: {summary.out_dir / 'manifest.json'}")
    return 0
