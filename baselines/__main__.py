"""Print accuracy against the number of moves for every baseline and the oracle.

    python -m baselines --dataset synth --arm left [--max-starts 5000]
"""

from __future__ import annotations

import argparse
import sys

import pandas as pd

from aorbench.errors import cli_entry
from aorbench.evaluate import EvalConfig, evaluate
from aorbench.nn import set_threads
from aorbench.tracks import TrackSet
from baselines import Oracle, RandomContinuous, RandomDiscrete, RandomFullMove, Sequential, SingleView
from data.registry import DATASETS, load_dataset

BASELINES = {
    "single view": SingleView,
    "sequential": Sequential,
    "random (continuous)": RandomContinuous,
    "random (discrete)": RandomDiscrete,
    "random full move (+-512)": RandomFullMove,
    "oracle (cheats)": Oracle,
}


@cli_entry
def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        prog="python -m baselines", description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--dataset", default="synth", choices=DATASETS)
    parser.add_argument("--germs-dir", help="folder of the GERMS pickles (for --dataset germs)")
    parser.add_argument("--arm", default="left", help="left or right")
    parser.add_argument("--horizon", type=int, default=12, help="moves per episode (T)")
    parser.add_argument("--max-starts", type=int, default=None, help="evaluate from a seeded subsample of starts")
    args = parser.parse_args(argv)
    set_threads(1)
    dataset = load_dataset(args.dataset, germs_dir=args.germs_dir)
    tracks = TrackSet.from_dataset(dataset, args.arm, "test")
    config = EvalConfig(horizon=args.horizon, max_starts=args.max_starts)
    columns = {
        name: evaluate(make(), tracks, config).table.set_index("k")["accuracy"] for name, make in BASELINES.items()
    }
    table = pd.DataFrame(columns)
    print(f"accuracy after k moves on {dataset.name} ({args.arm} arm, test split, {len(tracks.positions)} frames)")
    print(table.to_string(float_format=lambda v: f"{v:.3f}"))
    return 0


if __name__ == "__main__":
    sys.exit(main())
