"""``myomesh config init PATH [--experiment NAME]``: write the commented study-config template."""

from __future__ import annotations

from pathlib import Path

from myomesh.errors import InputError

NAME = "config"
HELP = "study config helpers: 'init PATH' writes a commented template"


def add_arguments(parser) -> None:
    from myomesh.pipelines.experiment import PHANTOM_DEFAULT
    sub = parser.add_subparsers(dest="action", metavar="ACTION", required=True)
    init = sub.add_parser("init", help="write the commented template to PATH")
    init.add_argument("path", help="the YAML file to write (refused if it exists)")
    init.add_argument("--force", action="store_true", help="overwrite an existing file")
    init.add_argument("--experiment", default=PHANTOM_DEFAULT,
                      help=f"the experiment whose section to write (default {PHANTOM_DEFAULT}; "
                           "myomesh experiments lists them)")


def run(args) -> int:
    from myomesh.atomic import write_text
    from myomesh.pipelines.config import load_config, template
    path = Path(args.path)
    if path.exists() and not args.force:
        raise InputError("already exists (use --force to overwrite)", where=path)
    if path.is_dir():
        raise InputError("is a folder; give a file name such as study.yaml", where=path)
    write_text(path, template(args.experiment))
    load_config(path)       # the template must parse to the defaults
    print(f"wrote {path}")
    return 0
