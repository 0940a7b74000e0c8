"""Print the baselines: accuracy against the number of moves, the blind family, the best blind
policy of each protocol setting (picked on the validation split) and the label-free ceilings.

    python -m baselines --dataset synth --arm left [--max-starts 2000] [--grid-step 32]

The protocol settings are those of the why-studies that change what a blind policy meets (their
evaluation fields; ``benchmarks.definitions.settings`` names them): the common protocol, first frames of each
track as starts, revisits that add no evidence, and targets that wrap at track ends.
"""

from __future__ import annotations

import argparse
import dataclasses
import sys

import pandas as pd

from aorbench.errors import cli_entry
from aorbench.evaluate import EvalConfig, evaluate
from aorbench.nn import set_threads
from aorbench.tracks import TrackSet
from baselines import (
    GRID_STEP,
    EvenSweep,
    EveryFrame,
    Oracle,
    RandomContinuous,
    RandomDiscrete,
    RandomFullMove,
    Sequential,
    SingleView,
    blind_family,
    choose_blind,
    member_name,
)
from data.registry import DATASETS, load_dataset

BASELINES = {
    "single view": SingleView,
    "sequential": Sequential,
    "random (continuous)": RandomContinuous,
    "random (discrete)": RandomDiscrete,
    "random full move (+-512)": RandomFullMove,
    "every frame (label-free ceiling)": EveryFrame,
    "even sweep (label-free ceiling)": EvenSweep,
    "oracle (cheats)": Oracle,
}

#: The protocol settings' evaluation fields (as ``benchmarks.definitions.settings`` defines them).
PROTOCOL_SETTINGS = {
    "common protocol": {},
    "first frame of each track": {"starts": "first_frame"},
    "revisits add no evidence": {"revisits": "no_evidence"},
    "wrap at track ends": {"boundary": "wrap"},
}


def best_blind_rows(val: TrackSet, test: TrackSet, config: EvalConfig, grid_step: int) -> list[dict]:
    """Per protocol setting: the member best on the validation split, its score there and on test."""
    family = blind_family(grid_step)
    rows = []
    for label, fields in PROTOCOL_SETTINGS.items():
        setting = dataclasses.replace(config, **fields)
        scores = {code: evaluate(make(), val, setting).table["accuracy"].iloc[-1] for code, make in family.items()}
        chosen = choose_blind(scores)
        test_table = evaluate(family[chosen](), test, setting).table
        ceilings = {
            name: evaluate(make(), test, setting).table["accuracy"].iloc[-1]
            for name, make in (("every frame", EveryFrame), ("even sweep", EvenSweep))
        }
        rows.append(
            {
                "setting": label,
                "best blind (validation)": member_name(chosen),
                "validation at T": scores[chosen],
                "test at T": test_table["accuracy"].iloc[-1],
                "every frame (ceiling)": ceilings["every frame"],
                "even sweep (ceiling)": ceilings["even sweep"],
            }
        )
    return rows


@cli_entry
def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        prog="python -m baselines", description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--dataset", default="synth", choices=DATASETS)
    parser.add_argument("--germs-dir", help="folder of the GERMS pickles (for --dataset germs)")
    parser.add_argument("--arm", default="left", help="left or right")
    parser.add_argument("--horizon", type=int, default=12, help="moves per episode (T)")
    parser.add_argument(
        "--max-starts",
        type=int,
        default=2000,
        help="evaluate from a seeded subsample of starts (default 2000, the quick profile's; 0: every frame)",
    )
    parser.add_argument("--grid-step", type=int, default=GRID_STEP, help="spacing of the constant moves (units)")
    args = parser.parse_args(argv)
    if args.max_starts < 0 or args.grid_step < 1:
        parser.error("--max-starts must be >= 0 and --grid-step >= 1")
    set_threads(1)
    dataset = load_dataset(args.dataset, germs_dir=args.germs_dir)
    tracks = TrackSet.from_dataset(dataset, args.arm, "test")
    val = TrackSet.from_dataset(dataset, args.arm, "val")
    config = EvalConfig(horizon=args.horizon, max_starts=args.max_starts or None)
    columns = {
        name: evaluate(make(), tracks, config).table.set_index("k")["accuracy"] for name, make in BASELINES.items()
    }
    where = f"{dataset.name} ({args.arm} arm, test split, {len(tracks.positions)} frames, {config.max_starts} starts)"
    print(f"accuracy after k moves on {where}")
    print(pd.DataFrame(columns).to_string(float_format=lambda v: f"{v:.3f}"))
    family = blind_family(args.grid_step)
    shown = [1, args.horizon // 2, args.horizon]
    members = pd.DataFrame(
        {
            member_name(code): evaluate(make(), tracks, config).table.set_index("k")["accuracy"].loc[shown]
            for code, make in family.items()
        }
    ).T.rename(columns=lambda k: f"k = {k}")
    print(f"\nthe blind family under the common protocol (test split; grid step {args.grid_step} units)")
    print(members.to_string(float_format=lambda v: f"{v:.3f}"))
    print(f"\nthe best blind policy per protocol setting (picked on validation), ceilings, k = {args.horizon}")
    best = pd.DataFrame(best_blind_rows(val, tracks, config, args.grid_step))
    print(best.to_string(index=False, float_format=lambda v: f"{v:.3f}"))
    return 0


if __name__ == "__main__":
    sys.exit(main())
