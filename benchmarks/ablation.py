"""Run one study (an ablation or a comparison) of the papers, then build the report.

    python -m benchmarks.ablation --list                  # every study and the figure it replicates
    python -m benchmarks.ablation vtm                     # TD3-VTM fig. 8: ours / woBC / woVTM
    python -m benchmarks.ablation capacity --profile paper --dataset rendered
    python -m benchmarks.ablation exploration --seeds 5 --arms left,right
    python -m benchmarks.ablation thesis-reacher --profile quick   # the thesis on MuJoCo Reacher
    python -m benchmarks.ablation validation --profile quick       # ours against SB3 on Pendulum-v1

Takes the options of ``python -m benchmarks.replicate`` (profiles, data sets, seeds, arms,
executors, --set, --dry-run) and stores runs in the same results folder, so runs shared with
other studies are reused, never redone.
"""

from __future__ import annotations

import argparse
import importlib
import sys

from aorbench.errors import OneLineParser, cli_entry
from benchmarks.definitions.studies import STUDIES, StudyUnavailable, get_study, resolve
from benchmarks.jobs.grid import add_grid_arguments, grid_options, run_cli

#: Studies on Gymnasium tasks, outside the viewpoint-planning grid: name -> (module, what it replicates).
#: Each module has its own ``main(argv)`` taking ``--profile smoke|quick|paper``.
GYM_STUDIES: dict[str, tuple[str, str]] = {
    "thesis-reacher": ("benchmarks.thesis", "thesis (DQN/DDPG/PPO reaching), Tables 6.1-6.4, Figs. 6.1-6.4"),
    "validation": ("benchmarks.validation", "all papers: our TD3/DDPG/PPO against SB3's on Gymnasium tasks"),
}


def study_listing() -> str:
    """One line per study: name, the paper figure it replicates, title, and availability."""
    width = max(len(name) for name in [*STUDIES, *GYM_STUDIES])
    lines = []
    for study in STUDIES.values():
        where = f"{study.paper}, {study.figure}" if study.figure else study.paper
        try:
            resolve(study)
            note = ""
        except StudyUnavailable as reason:
            note = f"  [unavailable: {str(reason).split(': ', 1)[1]}]"
        lines.append(f"{study.name:<{width}}  {where}: {study.title}{note}")
    lines += [f"{name:<{width}}  {what}" for name, (_, what) in GYM_STUDIES.items()]
    return "\n".join(lines)


def make_parser() -> OneLineParser:
    parser = OneLineParser(
        prog="python -m benchmarks.ablation", description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("name", nargs="?", metavar="NAME", help=f"the study: {', '.join(STUDIES)}")
    parser.add_argument("--list", action="store_true", help="name every study with the paper figure it replicates")
    add_grid_arguments(parser)
    return parser


@cli_entry
def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else list(argv)
    if argv and argv[0] in GYM_STUDIES:
        return importlib.import_module(GYM_STUDIES[argv[0]][0]).main(argv[1:])
    parser = make_parser()
    args = parser.parse_args(argv)
    if args.list:
        print(study_listing())
        return 0
    if args.name is None:
        parser.error("name a study (python -m benchmarks.ablation --list shows them)")
    return run_cli(grid_options(args), [get_study(args.name)], strict=True)


if __name__ == "__main__":
    sys.exit(main())
