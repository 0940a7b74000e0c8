"""Build (or load from the cache) a data set and print its summary.

    python -m data.build synth [--set ambiguity=0.6 --set seed=1]
    python -m data.build rendered
    python -m data.build germs --germs-dir /path/to/VGG-Beliefs
"""

from __future__ import annotations

import argparse
import sys

from aorbench.config import parse_overrides
from aorbench.errors import cli_entry
from data.registry import DATASETS, load_dataset


def summary(dataset) -> str:
    frames = dataset.frames
    lines = [f"data set {dataset.name}  hash {dataset.hash[:16]}  folder {dataset.folder}"]
    counts = frames.groupby(["arm", "split"]).agg(tracks=("track", "nunique"), frames=("frame", "size"))
    lines.append(counts.to_string())
    accuracy = dataset.manifest.get("single_view_accuracy")
    if accuracy:
        lines.append("classifier single-view accuracy: " + ", ".join(f"{k} {v:.3f}" for k, v in accuracy.items()))
    return "\n".join(lines)


@cli_entry
def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m data.build", description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("dataset", choices=DATASETS, help="which data set to build")
    parser.add_argument("--germs-dir", help="folder of the six GERMS pickles (for germs)")
    parser.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                        help="override a field of the data set's config (JSON value)")
    args = parser.parse_args(argv)
    dataset = load_dataset(args.dataset, germs_dir=args.germs_dir, **parse_overrides(args.set))
    print(summary(dataset))
    return 0


if __name__ == "__main__":
    sys.exit(main())
