"""The thesis-reacher and validation studies: CI smokes of both, and their summary rules."""

from __future__ import annotations

import json

import numpy as np
import pytest

from benchmarks import ablation, thesis, validation
from benchmarks.definitions.gymnasium import thesis_definition, validation_definition
from benchmarks.reporting.gymnasium import thesis_claims, thesis_report, validation_summary
from benchmarks.reporting.stats import Verdict
from benchmarks.running.gymnasium import thesis_runner, validation_runner


def test_both_studies_are_listed():
    listing = ablation.study_listing()
    assert "thesis-reacher" in listing and "validation" in listing


def test_thesis_reacher_smoke_builds_the_report(tmp_path):
    """One seed of a DQN, DDPG, discrete and continuous PPO cell, one detection and two pixel runs."""
    code = ablation.main(["thesis-reacher", "--profile", "smoke", "--results", str(tmp_path / "r"),
                          "--report-dir", str(tmp_path / "p")])  # fmt: skip
    assert code == 0
    runs = thesis_report.load_runs(tmp_path / "r" / "thesis" / "smoke")
    assert set(runs) == set(thesis_definition.PROFILES["smoke"].cells)
    detection = runs["dqn-detection-N5"][0]["detection"]
    assert detection["steps"] >= 256 and 0 <= detection["fallbacks"] <= detection["steps"]
    assert runs["ppo-pixels-continuous"][0]["frame_size"] == 40
    assert runs["dqn-pixels-N5"][0]["frame_size"] == 40 and runs["dqn-pixels-N5"][0]["steps"] == 256
    for rows in runs.values():
        assert len(rows[0]["episode_returns"]) == rows[0]["steps"] // 128
        assert len(rows[0]["episode_quality"]) == len(rows[0]["episode_returns"])
        assert len(rows[0]["greedy"]["returns"]) == len(rows[0]["greedy"]["quality"]) == 4
        assert rows[0]["protocol"] == thesis_runner.protocol(thesis_definition.PROFILES["smoke"])
        # Every training episode's return is its distance part plus its control part.
        for ret, quality in zip(rows[0]["episode_returns"], rows[0]["episode_quality"], strict=True):
            assert ret == pytest.approx(quality["distance_return"] + quality["control_return"], abs=1e-6)
    assert runs["dqn-detection-N5"][0]["greedy"]["detection"]["steps"] >= 4 * 128
    report = (tmp_path / "p" / "smoke" / "report.md").read_text()
    needles = ("Table 6.1", "Table 6.4", "-77.39", "not learned", "| C3 |", "| C11 |", "Detection over 20 resets",
               "What the policy does", "share of the stated budget", "Return scales")  # fmt: skip
    for needle in needles:
        assert needle in report
    # Each table also stands on its own in tables/NAME.md, which the docs' generated blocks read.
    for name in ("table-6.1", "table-6.2", "table-6.3", "table-6.4", "quality", "claims_summary"):
        assert (tmp_path / "p" / "smoke" / "tables" / f"{name}.md").read_text() in report
    # The DQN pixel run gives C2's statistic (C2 and C3 compare every N, which smoke does not run).
    tables = thesis_claims.ThesisTables(runs)
    pixels = thesis_claims.cell_group(thesis_definition.Cell("6.1", "pixels", 5))
    values, missing = thesis_claims.COMMON_AUC.per_seed(tables, pixels, "reacher", 0)
    assert missing is None and values.size == 1 and np.isfinite(values).all()
    results = {result.claim.id: result for result in thesis_claims.evaluate(runs)}
    assert results["C2"].verdict is Verdict.NOT_RUN and results["C1"].verdict is Verdict.NOT_RUN
    assert (tmp_path / "p" / "smoke" / "figure-6.4.png").exists()
    scales = json.loads((tmp_path / "r" / "thesis" / "smoke" / "scales.json").read_text())
    assert set(scales) == {"continuous", "N5", "N7", "N11"} and all(-300 < v < -50 for v in scales.values())
    # Rebuilding from the stored runs alone gives the same report.
    thesis_report.build(tmp_path / "r" / "thesis" / "smoke", tmp_path / "again")
    assert (tmp_path / "again" / "report.md").read_text() == report


def test_validation_smoke_trains_both_sides(tmp_path):
    code = ablation.main(["validation", "--profile", "smoke", "--cases", "pendulum-td3,pendulum-ppo,pendulum-dqn",
                          "--seeds", "2", "--eval-episodes", "5", "--results", str(tmp_path)])  # fmt: skip
    assert code == 0
    folder = tmp_path / "validation"
    summary = json.loads((folder / "summary-smoke.json").read_text())
    assert [line["case"] for line in summary] == ["pendulum-td3", "pendulum-ppo", "pendulum-dqn"]
    assert all(line["verdict"] in ("equivalent", "different", "inconclusive") for line in summary)
    assert summary[0]["zoo"]["mean"] == -151.855 and "zoo" not in summary[2]  # no published DQN on Pendulum
    assert summary[0]["margin"] == pytest.approx(0.1 * abs(summary[0]["random_return"]))
    row = json.loads((folder / "pendulum-td3-ours-smoke-seed0.json").read_text())
    assert row["steps"] == 400 and len(row["curve_returns"]) == 2
    assert row["eval_episodes"] == 5 and row["warm_up"] == validation_definition.WARM_UP
    # A stored run of another evaluation is refused, not mixed in.
    code = validation.main(
        ["--profile", "smoke", "--cases", "pendulum-td3", "--seeds", "1", "--results", str(tmp_path)]
    )
    assert code == 2


def _row(side: str, value: float, seed: int) -> dict:
    return {"case": "c", "side": side, "final_return": value, "wall_s": 1.0, "seed": seed}


def test_validation_verdict_is_tost_equivalence_with_non_inferiority_beside():
    mean, low, high = validation_summary.t_interval(np.array([-150.0, -160.0, -170.0]))
    assert mean == -160.0 and low == pytest.approx(-160 - 4.303 * 10 / np.sqrt(3), abs=0.01) and high > mean
    sb3 = np.array([-150.0, -160.0, -170.0])
    # ours - SB3 = -5, se sqrt(100/3 + 100/3) = 8.165, df 4: 90% CI -5 -+ 2.132 x 8.165 = [-22.4, 12.4].
    same = validation_summary.verdicts(sb3 - 5.0, sb3, margin=25.0)
    np.testing.assert_allclose(same["ci90"], [-5 - 2.1318 * 8.165, -5 + 2.1318 * 8.165], atol=0.02)
    assert same["verdict"] == "equivalent" and same["non_inferiority"] == "non-inferior"
    assert validation_summary.verdicts(sb3 - 5.0, sb3, margin=20.0)["verdict"] == "inconclusive"  # -22.4 < -20
    worse = validation_summary.verdicts(sb3 - 150.0, sb3, margin=25.0)
    assert worse["verdict"] == "different" and worse["non_inferiority"] == "inferior"
    better = validation_summary.verdicts(sb3 + 150.0, sb3, margin=25.0)
    assert better["verdict"] == "different" and better["non_inferiority"] == "non-inferior"
    one_seed = validation_summary.verdicts(np.array([-160.0]), np.array([-160.0]), margin=25.0)
    assert one_seed["verdict"] == one_seed["non_inferiority"] == "inconclusive"
    rows = [*(_row("sb3", v, i) for i, v in enumerate(sb3)), *(_row("ours", v - 5, i) for i, v in enumerate(sb3))]
    line = validation_summary.summarise(rows, {"c": -250.0})[0]
    assert line["margin"] == 25.0 and line["verdict"] == "equivalent" and "zoo" not in line
    assert validation_summary.side_text(line["ours"]).startswith("-165.0 [") and "-5.0 [-22." in (
        validation_summary.difference_text(line["difference"])
    )


def test_a_validation_side_of_one_seed_shows_no_interval():
    rows = [_row("ours", -149.5, 0), _row("sb3", -148.2, 0)]
    line = validation_summary.summarise(rows, {"c": -1261.0})[0]
    assert validation_summary.side_text(line["ours"]) == "-149.5 (1 seed)"
    assert validation_summary.difference_text(line["difference"]) == "-1.3 (no interval: 1 seed a side)"
    table = validation_summary.markdown([line])
    assert "nan" not in table and "[-149.5, -149.5]" not in table


def test_bad_study_input_is_one_line(tmp_path, capsys):
    assert ablation.main(["thesis-reacher", "--profile", "huge", "--results", str(tmp_path)]) == 2
    assert ablation.main(["thesis-reacher", "--profile", "smoke", "--cells", "sac-*", "--results", str(tmp_path)]) == 2
    assert ablation.main(["validation", "--profile", "smoke", "--cases", "nope", "--results", str(tmp_path)]) == 2
    errors = capsys.readouterr().err.strip().splitlines()
    assert errors == [
        "error: unknown profile 'huge' (choose from smoke, quick, paper)",
        "error: --cells 'sac-*' matches no cell of profile 'smoke'",
        errors[2],
    ]
    assert errors[2].startswith("error: unknown validation case 'nope'")


def test_validation_smoke_on_reacher_v5_for_every_algorithm(tmp_path):
    """TD3, DDPG, PPO and the discretised DQN on Reacher-v5 (Gymnasium defaults), both sides."""
    cases = ["reacher-td3", "reacher-ddpg", "reacher-ppo", "reacher-dqn", "thesis-dqn", "thesis-ddpg", "thesis-ppo"]
    argv = ["--profile", "smoke", "--cases", ",".join(cases), "--seeds", "1", "--eval-episodes", "3"]
    assert validation.main([*argv, "--out", str(tmp_path)]) == 0  # the deprecated flag: the folder itself
    summary = json.loads((tmp_path / "summary-smoke.json").read_text())
    assert [line["case"] for line in summary] == cases
    for line in summary:
        assert line["verdict"] == "inconclusive"  # one seed: no interval
        assert np.isfinite(line["ours"]["mean"]) and np.isfinite(line["sb3"]["mean"])
    dqn = json.loads((tmp_path / "reacher-dqn-ours-smoke-seed0.json").read_text())
    assert dqn["steps"] == 400 and len(dqn["curve_returns"]) == 400 // 50  # Reacher-v5's 50-step episodes
    thesis_dqn = json.loads((tmp_path / "thesis-dqn-sb3-smoke-seed0.json").read_text())
    assert len(thesis_dqn["curve_returns"]) == 512 // 128  # the thesis's 128-step episodes


def test_sb3_warms_up_as_ours_does_and_its_ddpg_gets_the_thesiss_two_learning_rates():
    case = validation_definition.CASES["thesis-ddpg"]
    model, _, _ = validation_runner.train_sb3(case, 300, 0)
    assert [g["lr"] for g in model.actor.optimizer.param_groups] == [1e-4]
    assert [g["lr"] for g in model.critic.optimizer.param_groups] == [1e-3]
    obs = np.zeros((1, 10), dtype=np.float32)
    obs[0, :2] = 1.0  # cos of both joints
    model._last_obs = obs
    action, _ = model._sample_action(10**9, None, 1)  # "still warming up": SB3 itself would act at random
    np.testing.assert_allclose(action, model.predict(obs, deterministic=True)[0], atol=1e-6)


def test_greedy_evaluation_uses_no_exploration():
    import torch

    from aorbench.gymnasium.reacher import ReacherConfig, make_reacher
    from methods import dql
    from methods.gymnasium import ppo

    q = torch.nn.Linear(10, 25)
    policy = dql.EpsilonGreedyPolicy(10, (), 25, epsilon=1.0, q=q)  # acting would be uniformly random
    obs = torch.randn(64, 10)
    act = thesis_runner.greedy_act(policy)
    assert torch.equal(act(obs), q(obs).argmax(-1))
    sampling = ppo.PPOPolicy((10,), "continuous", 2, 0, ppo.Config(), action="sample")
    with pytest.raises(Exception, match="mean action"):
        thesis_runner.greedy_act(sampling)
    mean = ppo.PPOPolicy((10,), "continuous", 2, 0, ppo.Config(mean_activation="tanh"), action="mean")
    out = thesis_runner.greedy_act(mean)(obs)
    # Table 5.5's tanh mean
    assert torch.equal(out, thesis_runner.greedy_act(mean)(obs)) and float(out.abs().max()) < 1.0
    # Zero torque (index 12 of 5 x 5 over [-1, 1]) in every episode: no control cost, return = distance part.
    config = ReacherConfig(actions="discrete", bins=5, episode_steps=8)
    def zero(o):
        return torch.full((o.shape[0],), 12)

    result = thesis_runner.evaluate_greedy(zero, lambda: make_reacher(config), 3, 100)
    assert len(result["returns"]) == len(result["quality"]) == 3
    for ret, quality in zip(result["returns"], result["quality"], strict=True):
        assert quality["control_return"] == 0.0 and ret == pytest.approx(quality["distance_return"])
    again = thesis_runner.evaluate_greedy(lambda o: torch.full((o.shape[0],), 12), lambda: make_reacher(config), 3, 100)
    assert again["returns"] == result["returns"]  # held-out targets: seeded, the same every time


def test_a_runs_folder_of_another_protocol_is_refused_and_the_dry_run_estimates(tmp_path, capsys):
    folder = tmp_path / "thesis" / "smoke"
    folder.mkdir(parents=True)
    old = {"cell": "ppo-feature-N5", "seed": 1, "steps": 640, "wall_s": 4.0}  # stored before protocol 2
    (folder / "ppo-feature-N5-seed1.json").write_text(json.dumps(old))
    argv = ["--profile", "smoke", "--cells", "ppo-feature-N5", "--results", str(tmp_path)]
    assert thesis.main([*argv, "--report-dir", str(tmp_path / "p")]) == 2
    assert "another protocol" in capsys.readouterr().err
    (folder / "ppo-feature-N5-seed1.json").unlink()
    quick = tmp_path / "thesis" / "quick"
    quick.mkdir()
    timed = {"cell": "ppo-feature-N5", "seed": 1, "steps": 1000, "wall_s": 50.0, "cpu_s": 20.0,
             "greedy": {"cpu_s": 5.0, "wall_s": 6.0}}  # fmt: skip
    (quick / "ppo-feature-N5-seed1.json").write_text(json.dumps(timed))
    assert (
        thesis.main(["--profile", "paper", "--cells", "ppo-feature-N*", "--results", str(tmp_path), "--dry-run"]) == 0
    )
    out = capsys.readouterr().out
    # 25 CPU seconds per 1,000 steps x 1e5 steps = 2,500 s = 0.69 core-h per run; 5 seeds each.
    assert "ppo-feature-N5: 0 done, 5 to do (100000 steps; est. 0.69 core-h each)" in out
    assert "ppo-feature-N7: 0 done, 5 to do (100000 steps; never timed here)" in out
    assert "total: est. 3.47 core-hours + 10 run(s) never timed here" in out
    assert not (tmp_path / "thesis" / "paper").exists()  # a dry run trains and writes nothing


def test_every_cell_runs_and_quick_pixel_cells_share_their_tables_warm_up():
    assert all(cell.runnable for cell in thesis_definition.all_cells()) and not thesis_definition.NOT_RUNNABLE
    quick, paper = thesis_definition.PROFILES["quick"], thesis_definition.PROFILES["paper"]
    pixels, feature = thesis_definition.Cell("6.1", "pixels", 7), thesis_definition.Cell("6.1", "feature", 7)
    assert thesis_definition.budget(pixels, quick) == 1_280 and thesis_definition.budget(feature, quick) == 5_120
    # a quarter of 1,280
    assert thesis_definition.warmup(pixels, quick) == thesis_definition.warmup(feature, quick) == 320
    ddpg = [thesis_definition.Cell("6.2", o, 0) for o in thesis_definition.OBSERVATIONS]
    assert {thesis_definition.warmup(c, quick) for c in ddpg} == {160}
    assert thesis_definition.budget(pixels, paper) == 100_000 and thesis_definition.warmup(pixels, paper) == 1_000


def test_auc_over_the_steps_all_cells_reached():
    def run(seed, returns):
        return {"seed": seed, "steps": 128 * len(returns), "wall_s": 1.0, "episode_returns": returns,
                "episode_steps": [128 * (i + 1) for i in range(len(returns))]}  # fmt: skip

    short, long = "dqn-pixels-N5", "dqn-feature-N5"  # both of Table 6.1
    tables = thesis_claims.ThesisTables(
        {short: [run(1, [-9.0, -1.0]), run(2, [-7.0, -3.0])], long: [run(1, [-5.0, -5.0, 100.0, 100.0])] * 2}
    )
    assert tables.common_steps("6.1") == 256
    groups = {o: thesis_claims.cell_group(thesis_definition.Cell("6.1", o, 5)) for o in ("pixels", "feature")}
    for group in groups.values():
        values, _ = thesis_claims.COMMON_AUC.per_seed(tables, group, "reacher", 0)
        assert values.tolist() == [-5.0, -5.0]  # the long cell's later episodes do not count
    whole, _ = thesis_claims.AUC.per_seed(tables, groups["feature"], "reacher", 0)
    assert whole.tolist() == [47.5, 47.5]


def test_parallel_workers_store_the_same_runs_as_one(tmp_path):
    cells = "ppo-feature-N5,ppo-feature-continuous"
    for workers in ("1", "2"):
        where = ["--results", str(tmp_path / workers), "--report-dir", str(tmp_path / f"p{workers}")]
        assert thesis.main(["--profile", "smoke", "--cells", cells, "--workers", workers, *where]) == 0
    one, two = (thesis_report.load_runs(tmp_path / w / "thesis" / "smoke") for w in ("1", "2"))
    assert set(one) == set(two) == set(cells.split(","))
    for name in one:
        assert one[name][0]["episode_returns"] == two[name][0]["episode_returns"]


def test_validation_workers_store_the_same_runs_as_one(tmp_path):
    argv = ["--profile", "smoke", "--cases", "pendulum-td3", "--seeds", "1", "--eval-episodes", "3"]
    for workers in ("1", "2"):
        assert validation.main([*argv, "--workers", workers, "--results", str(tmp_path / workers)]) == 0
    for side in ("ours", "sb3"):
        one, two = (json.loads((tmp_path / w / "validation" / f"pendulum-td3-{side}-smoke-seed0.json").read_text())
                    for w in ("1", "2"))  # fmt: skip
        assert one["curve_returns"] == two["curve_returns"] and one["final_return"] == two["final_return"]


def test_a_failed_validation_run_stops_nothing_else_and_is_one_error_line(tmp_path, monkeypatch, capsys):
    real = validation_runner.run_one

    def sb3_breaks(case, side, *args):
        if side == "sb3":
            raise RuntimeError("the replay buffer is full\nsecond line")
        return real(case, side, *args)

    monkeypatch.setattr(validation_runner, "run_one", sb3_breaks)
    argv = ["--profile", "smoke", "--cases", "pendulum-td3", "--seeds", "2", "--eval-episodes", "3", "--workers", "1"]
    assert validation.main([*argv, "--results", str(tmp_path)]) == 2
    stored = sorted(path.name for path in (tmp_path / "validation").glob("*-seed*.json"))
    assert stored == ["pendulum-td3-ours-smoke-seed0.json", "pendulum-td3-ours-smoke-seed1.json"]
    errors = [line for line in capsys.readouterr().err.splitlines() if line.startswith("error:")]
    assert errors == [
        "error: 2 validation run(s) failed (pendulum-td3 sb3 seed 0; pendulum-td3 sb3 seed 1): "
        "rerun the same command to retry"
    ]
    monkeypatch.setattr(validation_runner, "run_one", real)  # the same command again retries only those
    assert validation.main([*argv, "--results", str(tmp_path)]) == 0
    assert len(list((tmp_path / "validation").glob("*-seed*.json"))) == 4


def test_a_dry_run_with_nothing_timed_says_the_cost_is_not_known(tmp_path, capsys):
    argv = ["--profile", "paper", "--results", str(tmp_path), "--dry-run"]
    assert thesis.main([*argv, "--cells", "ppo-feature-N*", "--workers", "2"]) == 0
    assert "total: not known (15 run(s) never timed here)" in capsys.readouterr().out
    assert validation.main([*argv, "--cases", "pendulum-td3", "--seeds", "3", "--workers", "2"]) == 0
    assert "total: not known (6 run(s) never timed here)" in capsys.readouterr().out
    (tmp_path / "validation").mkdir()
    timed = {"case": "pendulum-td3", "side": "ours", "seed": 0, "steps": 100, "wall_s": 9.0, "cpu_s": 3.6}
    (tmp_path / "validation" / "pendulum-td3-ours-smoke-seed0.json").write_text(json.dumps(timed))
    assert validation.main([*argv, "--cases", "pendulum-td3", "--seeds", "3", "--workers", "2"]) == 0
    steps = validation_definition.CASES["pendulum-td3"].budgets["paper"]
    hours = 3 * 0.036 * steps / 3600  # 3 seeds of ours at 36 ms of CPU a step; SB3's side never timed
    assert f"total: est. {hours:.2f} core-hours + 3 run(s) never timed here; about {hours / 2:.2f} h on 2" in (
        capsys.readouterr().out
    )
