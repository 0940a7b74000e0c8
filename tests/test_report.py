"""The report built from a small set of synthetic run folders (written with write_run)."""

from __future__ import annotations

import base64
import io
import json
from html.parser import HTMLParser
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

import baselines
from aorbench.config import config_to_dict, replace_checked
from aorbench.dataset import BeliefDataset
from aorbench.evaluate import EvalConfig
from benchmarks.report import main
from benchmarks.reporting.builder import build_report
from benchmarks.store import results
from data.rendered_report import EXAMPLES_FILE
from data.store import cache_root, save
from methods.td3_vtm import DeterministicPolicy

# Its module fixtures are costly: under pytest-xdist (--dist loadgroup) its tests share one worker.
pytestmark = pytest.mark.xdist_group("test_report")


HORIZON = 4
N_CLASSES = 4


def npz(arrays: dict[str, np.ndarray]) -> bytes:
    buffer = io.BytesIO()
    np.savez(buffer, **arrays)
    return buffer.getvalue()


def tiny_dataset() -> BeliefDataset:
    """2 arms x test split x 2 tracks per object x 12 frames; beliefs lean to the true object."""
    rng = np.random.default_rng(0)
    frames, beliefs, track = [], [], 0
    for arm in ("left", "right"):
        for label in range(N_CLASSES):
            for _ in range(2):
                n = 12
                frames.append(
                    pd.DataFrame(
                        {
                            "track": track,
                            "frame": np.arange(n),
                            "position": np.arange(n) * 40.0,
                            "label": label,
                            "arm": arm,
                            "split": "test",
                        }
                    )
                )
                raw = rng.dirichlet(np.ones(N_CLASSES), size=n)
                raw[:, label] += rng.uniform(0.0, 0.6, size=n)
                beliefs.append(raw / raw.sum(axis=1, keepdims=True))
                track += 1
    examples = {  # what a rendered build keeps for its contact sheet: 2 example tracks x 3 frames
        "images": rng.integers(0, 255, size=(2, 3, 8, 8), dtype=np.uint8),
        "positions": np.array([[0.0, 40.0, 80.0], [0.0, 40.0, 80.0]]),
        "labels": np.array([0, 1]),
        "arms": np.array(["left", "right"]),
    }
    return BeliefDataset(
        pd.concat(frames, ignore_index=True),
        np.concatenate(beliefs),
        {"source": "synth"},
        extras={EXAMPLES_FILE: npz(examples)},
    )


def evaluation(level: float, slope: float, seed: int) -> pd.DataFrame:
    k = np.arange(HORIZON + 1)
    noise = 0.004 * np.sin(seed + 3 * k)
    accuracy = np.where(k == 0, 0.4, np.minimum(1.0, level + slope * k + noise))
    return pd.DataFrame({"k": k, "accuracy": accuracy, "entropy": 1.3 - 0.2 * k + noise, "n_starts": 96})


def curves(columns: dict[str, np.ndarray]) -> pd.DataFrame:
    return pd.DataFrame({"step": 100 * np.arange(1, 11), **columns})


RUNS = {
    # (method, variant): (arms, seeds, accuracy level at k=1, slope, curves)
    ("td3_vtm", "ours"): (("left",), 3, 0.62, 0.04, lambda s: curves({"episode_reward": np.linspace(-3, 2, 10) + s})),
    ("td3_vtm", "uniform"): (
        ("left",),
        3,
        0.55,
        0.02,
        lambda s: curves({"episode_reward": np.linspace(-3, 1, 10) + s}),
    ),
    ("single_view", "default"): (("left", "right"), 2, 0.40, 0.0, None),
    ("oracle", "default"): (("left",), 1, 0.90, 0.02, None),
    ("ppo_de", "BL+SSDN"): (  # c = 0 of figure 3: runs of an alias are stored under its canonical variant
        ("left",),
        2,
        0.5,
        0.01,
        lambda s: curves({"sigma_bar": np.geomspace(1.0, 0.05, 10) * (1 + 0.1 * s)}),
    ),
}


def policy_for(method: str):
    if method == "td3_vtm":
        return DeterministicPolicy(N_CLASSES, (8,), 512.0)
    return baselines.Oracle() if method == "oracle" else baselines.RandomContinuous()


def paper_method_config(method: str, variant: str) -> dict:
    """What a run at the paper's budget stores about its method (nothing for a baseline)."""
    from benchmarks.definitions import catalog

    entry = catalog.get_entry(method)
    if entry.baseline:
        return {}
    overrides = entry.variants[variant]
    return {
        "method": {"variant_overrides": overrides},
        "method_config": config_to_dict(replace_checked(entry.config_cls(), overrides)),
    }


def write_synthetic_runs(root: Path, dataset_hash: str, runs: dict = RUNS) -> None:
    for (method, variant), (arms, seeds, level, slope, make_curves) in runs.items():
        for arm in arms:
            for seed in range(seeds):
                key = results.RunKey("synth", dataset_hash, "quick", method, variant, arm, seed)
                results.write_run(
                    root,
                    key,
                    config={
                        **paper_method_config(method, variant),
                        "eval_config": config_to_dict(EvalConfig(horizon=HORIZON, seed=seed)),
                        "dataset": {"name": "synth", "hash": dataset_hash, "options": {}},
                    },
                    evaluation=evaluation(level, slope, seed),
                    curves=make_curves(seed) if make_curves else pd.DataFrame(),
                    policy=policy_for(method),
                    provenance={
                        "code": {"commit": "0123abcd", "dirty": False},
                        "packages": {"python": "3.11.9", "torch": "2.13.0"},
                        "dataset": {"name": "synth", "hash": dataset_hash},
                        "machine": {"node": "testbox", "platform": "Linux", "cpu_count": 2},
                        "wall_time_s": {"train": 2.0 + seed, "eval": 0.5},
                    },
                )


@pytest.fixture(scope="module")
def stored(tmp_path_factory):
    """A results folder of synthetic runs on a tiny data set in the (test) cache, and its report."""
    dataset = tiny_dataset()
    save(dataset, cache_root() / "synth-reporttest")
    results_folder = tmp_path_factory.mktemp("results")
    write_synthetic_runs(results_folder / results.RUNS_SUBFOLDER, dataset.hash)
    (results_folder / "bench").mkdir()
    (results_folder / "bench" / "benchmarks.json").write_text(
        json.dumps(
            {
                "machine_info": {"node": "testbox", "cpu": {"brand_raw": "Test CPU"}},
                "commit_info": {"id": "0123abcd", "dirty": False},
                "benchmarks": [
                    {
                        "fullname": "benchmarks/perf/test_env.py::test_step",
                        "stats": {"mean": 0.0012, "stddev": 0.0001, "min": 0.0011, "rounds": 50},
                    }
                ],
            }
        )
    )
    write_failures(results_folder, dataset.hash)
    write_thesis_and_validation(results_folder)
    out = tmp_path_factory.mktemp("report")
    build_report(results_folder, out)
    return results_folder, out


FAILED_ERROR = "FloatingPointError: critic loss is NaN at step 412"


def write_thesis_and_validation(results_folder: Path) -> None:
    """Thesis runs of continuous PPO (feature learns, detection less) and a validation summary, as
    the thesis and validation studies store them."""
    folder = results_folder / "thesis" / "smoke"
    folder.mkdir(parents=True)
    rng = np.random.default_rng(0)
    for observation, slope in (("feature", 100.0), ("detection", 20.0)):
        for seed in (1, 2, 4):
            returns = -300 + np.linspace(0, slope, 40) + rng.normal(0, 3, 40)
            row = {
                "cell": f"ppo-{observation}-continuous", "table": "6.4", "observation": observation, "bins": 0,
                "seed": seed, "steps": 5120, "wall_s": 10.0, "steps_per_s": 512.0, "frame_size": None,
                "episode_steps": [128 * (i + 1) for i in range(40)], "episode_returns": [float(x) for x in returns],
            }  # fmt: skip
            (folder / f"{row['cell']}-seed{seed}.json").write_text(json.dumps(row))
    (results_folder / "validation").mkdir()
    side = {"seeds": 5, "mean": -160.0, "ci": [-180.0, -140.0], "wall_s": 30.0}
    summary = [{"case": "pendulum-td3", "ours": side, "sb3": side, "verdict": "ok"}]
    (results_folder / "validation" / "summary-quick.json").write_text(json.dumps(summary))


def write_failures(results_folder: Path, dataset_hash: str) -> None:
    """Failure logs as the grid writes them: woBC seed 0 failed; ours seed 0 failed once and has
    succeeded since (its run folder is stored), so it no longer counts."""
    from benchmarks.running.executors import RunFailure
    from benchmarks.running.session import _write_failure

    for variant in ("woBC", "ours"):
        key = results.RunKey("synth", dataset_hash, "quick", "td3_vtm", variant, "left", 0)
        trace = f'Traceback (most recent call last):\n  File "methods/td3_vtm.py", line 1, in train\n{FAILED_ERROR}\n'
        _write_failure(results_folder, RunFailure(key, FAILED_ERROR, trace))


def read_csv(out: Path, name: str) -> pd.DataFrame:
    return pd.read_csv(out / "tables" / f"{name}.csv")


def test_leaderboard_ranks_methods_and_marks_the_cheat(stored):
    _, out = stored
    board = (out / "tables" / "leaderboard_left.md").read_text().splitlines()
    order = [line.split(" | ")[1] for line in board[2:]]
    assert order == ["TD3-VTM", "Single view", "Oracle (cheats)"]
    assert board[-1].startswith("| — |")
    data = read_csv(out, "leaderboard_left")
    mean = data[(data["method"] == "td3_vtm") & (data["statistic"] == "mean k=1..T")].iloc[0]
    per_seed = [evaluation(0.62, 0.04, s).query("k >= 1")["accuracy"].mean() for s in range(3)]
    assert mean["n_seeds"] == 3 and mean["mean"] == pytest.approx(np.mean(per_seed), abs=1e-6)
    assert mean["ci_low"] <= mean["mean"] <= mean["ci_high"]
    assert (out / "tables" / "leaderboard_left.tex").read_text().count(r"\toprule") == 1
    assert (out / "tables" / "leaderboard_right.csv").exists()


def test_claims_table_has_verdicts_and_names_missing_runs(stored):
    _, out = stored
    summary = read_csv(out, "claims_summary").set_index(["claim", "arm"])
    assert summary.loc[("td3-fig9", "left"), "verdict"] == "holds"
    assert summary.loc[("ppo-fig3-shrink", "left"), "verdict"] == "holds"
    assert summary.loc[("td3-fig5-planning", "left"), "verdict"] == "not run"
    assert "random/default (left)" in summary.loc[("td3-fig5-planning", "left"), "missing runs"]
    assert summary.loc[("td3-fig9", "right"), "verdict"] == "not run"
    details = read_csv(out, "claims")
    row = details[(details["claim"] == "td3-fig9") & (details["arm"] == "left") & details["primary"]].iloc[0]
    assert row["ci_low"] > 0 and row["horizon"] == HORIZON


def test_figures_are_drawn_captioned_and_missing_ones_listed_with_a_command(stored):
    _, out = stored
    for name in ("td3-comparison", "td3-entropy", "td3-track", "sampling", "entropy"):
        assert (out / "figures" / f"{name}.png").read_bytes()[:4] == b"\x89PNG", name
        assert (out / "figures" / f"{name}.svg").read_text().lstrip().startswith("<?xml")
    assert not (out / "figures" / "ildde.png").exists()  # neither ILDDE nor full was run
    report = (out / "report.md").read_text()
    assert "replicates TD3-VTM (Sun et al. 2023), Fig. 7" in report
    assert "python -m benchmarks.replicate --only ildde --profile quick --dataset synth" in report
    track = pd.read_csv(out / "figures" / "td3-track.csv")
    assert list(track["k"]) == list(range(HORIZON + 1))
    page = (out / "report.html").read_text()
    assert page.count("data:image/png;base64,") >= 5 and "<table>" in page
    assert 'src="figures/' not in page


def test_report_sections_and_provenance(stored):
    _, out = stored
    report = (out / "report.md").read_text()
    for heading in (
        "## Claims",
        "## Leaderboard",
        "## Figures",
        "## Data set",
        "## Methods",
        "## Deviations and interpretations",
        "## Provenance and cost",
        "## Performance",
        "## Not run",
    ):
        assert heading in report
    assert "benchmarks/perf/test_env.py::test_step" in report
    cost = read_csv(out, "cost")
    assert cost["runs"].sum() == sum(len(arms) * seeds for arms, seeds, *_ in RUNS.values())
    assert cost["train_cpu"].isna().all()  # these runs' provenance holds no CPU time (shown "n/a")
    dataset = read_csv(out, "dataset")
    assert dataset.loc[0, "tracks"] == 2 * 2 * N_CLASSES and dataset.loc[0, "images"] == 2 * 2 * N_CLASSES * 12
    assert "0123abcd" in (out / "tables" / "provenance_commits.md").read_text()
    assert (out / "figures" / "contact_sheet.png").read_bytes()[:4] == b"\x89PNG"


def test_rebuild_is_byte_identical_and_replaces_only_its_own_outputs(stored, tmp_path):
    results_folder, first = stored
    (tmp_path / "figures").mkdir()
    (tmp_path / "figures" / "stale.png").write_bytes(b"old")
    (tmp_path / "README.md").write_text("kept")
    assert main(["--results", str(results_folder), "--out", str(tmp_path)]) == 0
    assert (tmp_path / "README.md").read_text() == "kept"
    (tmp_path / "README.md").unlink()
    files = sorted(path.relative_to(first) for path in first.rglob("*") if path.is_file())
    assert files == sorted(path.relative_to(tmp_path) for path in tmp_path.rglob("*") if path.is_file())
    assert len(files) > 50
    for relative in files:
        assert (first / relative).read_bytes() == (tmp_path / relative).read_bytes(), relative


def run_cli(args: list[str], capsys) -> tuple[int, str]:
    status = main(args)
    return status, capsys.readouterr().err


def test_no_results_is_a_one_line_error(tmp_path, capsys):
    status, err = run_cli(["--results", str(tmp_path / "nothing"), "--out", str(tmp_path / "out")], capsys)
    assert status == 2 and err.count("\n") == 1 and err.startswith("error: no stored runs")
    assert not (tmp_path / "out").exists()


def test_mixed_data_sets_are_refused(tmp_path, capsys):
    one = {("random", "default"): (("left",), 1, 0.5, 0.0, None)}
    write_synthetic_runs(tmp_path / "res" / "runs", "aa" * 32, one)
    write_synthetic_runs(tmp_path / "res" / "runs", "bb" * 32, one)
    status, err = run_cli(["--results", str(tmp_path / "res"), "--out", str(tmp_path / "out")], capsys)
    assert status == 2 and err.count("\n") == 1 and "mix results of different data sets" in err
    assert not (tmp_path / "out").exists()


def test_corrupt_run_folder_and_unknown_profile_are_refused(tmp_path, capsys):
    write_synthetic_runs(tmp_path / "res" / "runs", "aa" * 32, {("random", "default"): (("left",), 2, 0.5, 0.0, None)})
    status, err = run_cli(
        ["--results", str(tmp_path / "res"), "--profile", "paper", "--out", str(tmp_path / "out")], capsys
    )
    assert status == 2 and "no runs of profile 'paper'" in err
    folder = results.run_folders(tmp_path / "res" / "runs")[0]
    (folder / results.EVALUATION_FILE).write_text("k,accuracy\n0,1.0\n")
    status, err = run_cli(["--results", str(tmp_path / "res"), "--out", str(tmp_path / "out")], capsys)
    assert status == 2 and err.count("\n") == 1 and folder.name in err and "checksum" in err
    assert not (tmp_path / "out").exists()


def test_the_performance_table_gives_ratios_to_the_group_reference_and_the_machine_unit(tmp_path):
    from benchmarks.reporting import tables

    def bench(name, group, mean, role=None, **extra):
        info = {**extra, **({"role": role} if role else {})}
        return {"name": name, "group": group, "stats": {"mean": mean, "stddev": 0.0, "rounds": 5}, "extra_info": info}

    report = {
        "machine_info": {"node": "box", "cpu": {"brand_raw": "cpu"}},
        "commit_info": {"id": "abc", "dirty": False},
        "benchmarks": [
            bench("unit", "machine-unit", 0.002, "machine_unit"),
            bench("plain", "td3-step", 0.010, "reference"),
            bench("vtm", "td3-step", 0.012, ratio=1.2),
            bench("tree", "sum-tree", 0.001),
        ],
    }
    (tmp_path / "bench.json").write_text(json.dumps(report))
    table = tables.performance_table([tmp_path / "bench.json"]).display.set_index("benchmark")
    assert table.loc["vtm", "x reference"] == "1.20" and table.loc["plain", "x reference"] == "reference"
    assert table.loc["vtm", "x machine unit"] == "6.0" and table.loc["tree", "x machine unit"] == "0.5"
    assert table.loc["tree", "x reference"] == tables.MISSING and "ratio 1.2" in table.loc["vtm", "its own figures"]


def test_failed_runs_are_listed_and_their_claims_read_failed_run(stored):
    _, out = stored
    report = (out / "report.md").read_text()
    section = report.split("## Failed runs", 1)[1].split("\n## ", 1)[0]
    assert FAILED_ERROR in section and "woBC" in section
    assert "| ours |" not in section  # it failed once, then succeeded
    failed = read_csv(out, "failed_runs")
    assert list(failed["variant"]) == ["woBC"] and list(failed["error"]) == [FAILED_ERROR]
    summary = read_csv(out, "claims_summary").set_index(["claim", "arm"])
    assert summary.loc[("td3-fig8-order", "left"), "verdict"] == "failed run"
    assert FAILED_ERROR in summary.loc[("td3-fig8-order", "left"), "why"]
    assert summary.loc[("td3-fig9", "left"), "verdict"] == "holds"  # does not rest on woBC


def test_every_claim_carries_its_budget_fraction(stored):
    _, out = stored
    details = read_csv(out, "claims")
    trained = details[details["claim"] == "td3-fig9"]
    assert (trained["budget_fraction"] == 1.0).all()  # the synthetic runs store the paper's config
    summary = read_csv(out, "claims_summary").set_index(["claim", "arm"])
    assert summary.loc[("td3-fig9", "left"), "budget"] == "100%"


def test_mixed_evaluation_protocols_are_refused(tmp_path, capsys):
    one = {("random", "default"): (("left",), 2, 0.5, 0.0, None)}
    write_synthetic_runs(tmp_path / "res" / "runs", "aa" * 32, one)
    folder = results.run_folders(tmp_path / "res" / "runs")[0]
    config = json.loads((folder / results.CONFIG_FILE).read_text())
    config["eval_config"]["boundary"] = "wrap"  # as --set eval.boundary='"wrap"' would store it
    (folder / results.CONFIG_FILE).write_text(json.dumps(config))
    checksums = json.loads((folder / results.CHECKSUMS_FILE).read_text())
    checksums[results.CONFIG_FILE] = results._sha256(folder / results.CONFIG_FILE)
    (folder / results.CHECKSUMS_FILE).write_text(json.dumps(checksums))
    status, err = run_cli(["--results", str(tmp_path / "res"), "--out", str(tmp_path / "out")], capsys)
    assert status == 2 and err.count("\n") == 1 and "mix 2 evaluation protocols" in err and "eval.boundary" in err
    assert not (tmp_path / "out").exists()


class PageParser(HTMLParser):
    """The ids, in-page links, images and tables (with their body rows) of an HTML page."""

    def __init__(self) -> None:
        super().__init__()
        self.ids: list[str] = []
        self.links: list[str] = []
        self.images: list[str] = []
        self.table_rows: list[int] = []
        self.verdict_cells: list[str] = []
        self._in_body = False

    def handle_starttag(self, tag, attrs):
        attributes = dict(attrs)
        if "id" in attributes:
            self.ids.append(attributes["id"])
        if tag == "a" and attributes.get("href", "").startswith("#"):
            self.links.append(attributes["href"][1:])
        if tag == "img":
            self.images.append(attributes.get("src", ""))
        if tag == "table":
            self.table_rows.append(0)
        if tag == "tbody":
            self._in_body = True
        if tag == "tr" and self._in_body:
            self.table_rows[-1] += 1
        if tag == "td" and attributes.get("class", "").startswith("v-"):
            self.verdict_cells.append(attributes["class"])

    def handle_endtag(self, tag):
        if tag == "tbody":
            self._in_body = False


def test_html_embeds_every_figure_resolves_every_anchor_and_fills_every_table(stored):
    _, out = stored
    page = (out / "report.html").read_text()
    parser = PageParser()
    parser.feed(page)
    drawn = sorted((out / "figures").glob("*.png"))
    assert len(parser.images) == len(drawn) and len(drawn) >= 6
    embedded = {
        base64.b64decode(src.split(",", 1)[1]) for src in parser.images if src.startswith("data:image/png;base64,")
    }
    assert embedded == {path.read_bytes() for path in drawn}  # every figure, and nothing else, embedded
    assert len(parser.ids) == len(set(parser.ids))
    assert parser.links and set(parser.links) <= set(parser.ids)
    assert all(rows > 0 for rows in parser.table_rows) and len(parser.table_rows) >= 10
    assert {"v-holds", "v-failed-run", "v-not-run"} <= set(parser.verdict_cells)
    assert "<details>" in page and "rows: click to open" in page


def test_the_report_opens_with_its_summary(stored):
    _, out = stored
    report = (out / "report.md").read_text()
    assert report.index("## Summary") < report.index("- [Claims](#claims)") < report.index("## Claims")
    summary = report.split("## Summary", 1)[1].split("\n## ", 1)[0]
    assert "![headline](figures/headline.png)" in summary
    assert (out / "figures" / "headline.png").read_bytes()[:4] == b"\x89PNG"
    counts = read_csv(out, "verdict_counts").set_index("paper")
    claims = read_csv(out, "claims_summary")
    assert counts["claims"].sum() == len(claims)
    assert (
        counts.loc["TD3-VTM", "holds"] == (claims["claim"].str.startswith("td3") & (claims["verdict"] == "holds")).sum()
    )
    # the findings are computed: the oracle's gap at k = T from the synthetic levels
    oracle = evaluation(0.90, 0.02, 0).query("k == @HORIZON")["accuracy"].iloc[0]
    best = np.mean([evaluation(0.62, 0.04, s).query("k == @HORIZON")["accuracy"].iloc[0] for s in range(3)])
    assert f"TD3-VTM with {best:.3f}" in summary and f"oracle's {oracle:.3f}" in summary
    # the oracle has one seed: its gap is a descriptive number, not an interval
    assert "(descriptive, 1 seed) below the oracle's" in summary and "Claims (per claim and arm)" in summary


def test_thesis_claims_and_the_sb3_validation_join_the_main_report(stored):
    _, out = stored
    summary = read_csv(out, "claims_summary").set_index(["claim", "arm"])
    assert summary.loc[("C7", "reacher"), "verdict"] == "holds"  # feature learns faster and higher
    assert summary.loc[("C1", "reacher"), "verdict"] == "not run"
    counts = read_csv(out, "verdict_counts").set_index("paper")
    assert counts.loc["thesis (Reacher)", "holds"] >= 1
    report = (out / "report.md").read_text()
    section = report.split("## Gymnasium tasks", 1)[1].split("\n## ", 1)[0]
    # the fixture's summary is in the format stored before the TOST verdict (no margin): its "ok" is
    # the old rule's and must not read as an equivalence
    assert "profile smoke" in section and "pendulum-td3" in section and "| old rule (ok): rerun |" in section
    assert (out / "tables" / "validation_quick.csv").exists()
