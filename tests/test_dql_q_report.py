"""The report's DQL table: does the stored Q depend on the state? Worked by hand on two tiny Q networks."""

from __future__ import annotations

import math
from pathlib import Path
from types import SimpleNamespace

import torch

from benchmarks.reporting import builder
from benchmarks.store.results import RunKey


class _Linear(torch.nn.Module):
    """Q(s) = s @ W: on beliefs e1, e2 the greedy values are the rows' maxima."""

    def __init__(self, weight: list[list[float]]) -> None:
        super().__init__()
        self.weight = torch.tensor(weight)

    def forward(self, obs: torch.Tensor) -> torch.Tensor:
        return obs @ self.weight


def test_q_table_by_hand(monkeypatch):
    keys = {
        RunKey("synth", "h", "paper", "dql", "original", "left", 0): _Linear([[1.0, 1.5], [1.0, 1.5]]),  # blind
        RunKey("synth", "h", "paper", "dql", "dqn", "left", 0): _Linear([[3.0, 1.0], [0.0, 2.0]]),
        RunKey("synth", "h", "paper", "td3_vtm", "ours", "left", 0): None,  # not DQL: left out
        RunKey("synth", "h", "paper", "dql", "original@history", "left", 0): None,  # another state: left out
    }
    configs = {key: {"eval_config": {"state": "belief"}} for key in keys}
    configs[RunKey("synth", "h", "paper", "dql", "original@history", "left", 0)] = {
        "eval_config": {"state": "belief+history"}
    }
    stored = SimpleNamespace(configs=configs, runs_root=Path("unused"))
    monkeypatch.setattr(builder.results, "load_run_policy", lambda root, key: SimpleNamespace(q=keys[key]))
    beliefs = torch.log(torch.tensor([[1.0, 1e-30], [1e-30, 1.0]]))  # e1 and e2 (exp gives them back)
    tracks = SimpleNamespace(log_beliefs=beliefs)
    monkeypatch.setattr(builder.TrackSet, "from_dataset", lambda dataset, arm, split: tracks)
    table = builder.dql_q_table(stored, dataset=object())
    rows = {row["variant"]: row for row in table.display.to_dict("records")}
    assert set(rows) == {"original", "dqn"}
    # original: Q(e1) = Q(e2) = (1, 1.5): greedy 1.5 twice, spread 0, one move (the second), gap 0.5.
    assert rows["original"]["Q spread (max - min)"] == "0" and rows["original"]["distinct greedy moves"] == "1"
    assert float(rows["original"]["action gap"]) == 0.5
    # dqn: Q(e1) = (3, 1), Q(e2) = (0, 2): greedy 3 and 2 (spread 1, std sqrt(0.5)), moves 0 and 1, gaps 2 and 2.
    assert rows["dqn"]["Q spread (max - min)"] == "1" and rows["dqn"]["distinct greedy moves"] == "2"
    assert math.isclose(float(rows["dqn"]["Q std"]), math.sqrt(0.5), rel_tol=1e-3)
    assert float(rows["dqn"]["action gap"]) == 2.0


def test_no_dql_run_no_table():
    key = RunKey("synth", "h", "paper", "random", "default", "left", 0)
    stored = SimpleNamespace(configs={key: {}}, runs_root=None)
    assert builder.dql_q_table(stored, dataset=object()) is None
