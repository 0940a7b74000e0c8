"""The blind family, the best blind policy and the label-free ceilings, worked by hand on tiny tracks."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch

import baselines
from aorbench.errors import ConfigError
from aorbench.evaluate import EvalConfig, evaluate, even_sweep_views, every_frame_views, fuse_views
from aorbench.record import TrainingRecord
from aorbench.tracks import TrackSet
from benchmarks.definitions import catalog
from tests.conftest import make_dataset

# three_class_tracks (conftest): track 0 at positions 0, 100, 200, 300 (label 0) with beliefs
# b0 = (.5, .3, .2), b1 = (.2, .7, .1), b2 = (.8, .1, .1), b3 = (0, .5, .5); track 1 at 1000, 1050,
# 1300 (label 2) with c0 = (.2, .3, .5), c1 = uniform, c2 = (.1, .1, .8). Starts: every frame (7).


def accuracy(policy, tracks, **fields) -> list[float]:
    return evaluate(policy, tracks, EvalConfig(horizon=2, **fields)).table["accuracy"].tolist()


def test_a_constant_move_by_hand(three_class_tracks):
    """+100 at every step, nearest pose at the ends. Track 0 (label 0): from 0, b0 right, b0 b1
    = (.1, .21, .02) wrong, then b2 (.08, .021, .002) right; from 100, b1 wrong, b1 b2 right, then b3
    wrong; from 200, b2 right, then b3 ties objects 1 and 2 (wrong) twice; from 300, b3 wrong
    throughout. Track 1 (label 2): from 1000, c0 right, then 1100 -> 1050 (c1, nothing changes) and
    from there 1150 -> 1050 again; from 1050, c1 uniform (argmax 0, wrong), and 1150 -> 1050 keeps it
    there, wrong; from 1300, right throughout."""
    assert accuracy(baselines.Constant(move=100), three_class_tracks) == pytest.approx([4 / 7, 3 / 7, 3 / 7])


def test_a_negative_constant_move_by_hand(three_class_tracks):
    """-100: track 0 from 300 goes b3 (wrong), b3 b2 = (0, .05, .05) tie -> 1 wrong, then b1 wrong;
    from 200: b2 right, b2 b1 = (.16, .07, .01) right, b0 right; from 100: b1 wrong, b1 b0 = (.1, .21,
    .02) wrong, b0 again (.05, .063, .004) wrong; from 0: b0 right, b0 b0 right, right. Track 1 from
    1300: c2 right, 1200 -> 1300 right, right; from 1050: wrong, 950 -> 1000 c0 right, right; from
    1000: right, 900 -> 1000 c0 c0 right, right."""
    assert accuracy(baselines.Constant(move=-100), three_class_tracks) == pytest.approx([4 / 7, 5 / 7, 5 / 7])


def test_the_family_has_every_size_and_sign_of_the_grid_and_the_other_blind_policies():
    codes = baselines.member_codes(grid_step=256)
    assert codes == (-512.0, -256.0, 256.0, 512.0, 1001.0, -1001.0, 2001.0, 2002.0, 2003.0)
    names = [baselines.member_name(code) for code in codes]
    assert names == [
        "constant -512",
        "constant -256",
        "constant +256",
        "constant +512",
        "sequential +1",
        "sequential -1",
        "random (continuous)",
        "random (discrete)",
        "random full move",
    ]
    assert len(baselines.member_codes()) == 32 + 5  # +-32 .. +-512 every 32 units, and five others
    made = [type(baselines.make_member(code)) for code in codes]
    assert made[:4] == [baselines.Constant] * 4 and made[4:6] == [baselines.Sequential] * 2
    assert baselines.make_member(-1001.0).direction == -1 and baselines.make_member(-256.0).move == -256.0
    assert made[6:] == [baselines.RandomContinuous, baselines.RandomDiscrete, baselines.RandomFullMove]
    with pytest.raises(ValueError):
        baselines.member_codes(grid_step=0)


def test_the_pick_is_the_highest_validation_score_ties_to_the_first():
    assert baselines.choose_blind({-64.0: 0.5, 64.0: 0.7, 1001.0: 0.7}) == 64.0
    assert baselines.choose_blind({-64.0: math.nan, 64.0: 0.1}) == 64.0
    with pytest.raises(ValueError):
        baselines.choose_blind({64.0: math.nan})


def test_best_blind_scores_every_member_on_the_validator_and_records_its_pick():
    """A validator that rates constant +64 highest: the run returns it and records every member."""
    record = TrainingRecord()

    def validator(policy):
        good = isinstance(policy, baselines.Constant) and policy.move == 64.0
        return {"val_accuracy": 0.9 if good else 0.5, "val_mean_accuracy": 0.1 if good else 0.4}

    record.set_validation(validator, 1)
    config = catalog.BestBlindConfig(grid_step=64)
    policy = catalog.train_best_blind(None, config, 0, record)
    assert isinstance(policy, baselines.Constant) and policy.move == 64.0
    frame = record.frame()
    assert len(frame) == 16 + 5 and frame["step"].tolist() == list(range(21))
    assert frame.loc[frame["chosen"] == 1.0, "member"].tolist() == [64.0]
    assert frame["val_accuracy"].max() == 0.9
    # On the mean over k it is the worst: that metric picks the first of the tied others (-512).
    record = TrainingRecord()
    record.set_validation(validator, 1)
    mean = catalog.train_best_blind(None, catalog.BestBlindConfig(64, "val_mean_accuracy"), 0, record)
    assert isinstance(mean, baselines.Constant) and mean.move == -512.0
    with pytest.raises(ConfigError, match="validate_every"):
        catalog.train_best_blind(None, config, 0, TrainingRecord())


def test_best_blind_validates_under_the_settings_protocol_but_reads_no_state():
    from benchmarks.definitions.profiles import get_profile
    from benchmarks.running.grid import DatasetRef, resolve_run

    entry = catalog.get_entry("best_blind")
    data = DatasetRef("synth", "0" * 64)
    wrap = resolve_run(entry, "default@wrap", get_profile("quick"), "left", 0, data, {})
    assert wrap.eval_config["boundary"] == "wrap" and wrap.eval_config["validate_every"] == 1
    assert wrap.eval_config["repeats"] == 1 and wrap.work == 0.0
    assert entry.canonical_variant("default@position") == "default"  # blind: one run for every state
    assert entry.canonical_variant("default@budget-10") == "default"  # nothing to train
    assert entry.canonical_variant("default@first-frame") == "default@first-frame"


# Label-free ceilings --------------------------------------------------------------------------------------
def test_every_frame_fuses_the_whole_track(three_class_tracks):
    """Track 0: b0 b1 b2 b3 = (0, .0105, .001): object 1, wrong; track 1: c0 c1 c2 = (.02, .03, .4),
    right. From k = 1 on: the 3 starts of track 1 of the 7; k = 0 is the start view."""
    assert accuracy(baselines.EveryFrame(), three_class_tracks) == pytest.approx([4 / 7, 3 / 7, 3 / 7])
    views = every_frame_views(three_class_tracks, torch.tensor([0, 1]))
    assert views.tolist() == [[0, 1, 2, 3], [4, 5, 6, -1]]


def test_even_sweep_views_by_hand(three_class_tracks):
    """k = 2 over track 0 (0..300): targets 0, 150, 300; 150 is as far from 100 as from 200 and the
    nearest-pose rule takes the lower. Track 1 (1000..1300): 1150 is nearer 1050 than 1300."""
    tracks = three_class_tracks
    assert even_sweep_views(tracks, torch.tensor([0, 1]), 2).tolist() == [[0, 1, 3], [4, 5, 6]]
    assert even_sweep_views(tracks, torch.tensor([0, 1]), 1).tolist() == [[0, 3], [4, 6]]
    # k = 1: b0 b3 = (0, .15, .1) wrong, c0 c2 right; k = 2: b0 b1 b3 = (0, .105, .01) wrong, right.
    assert accuracy(baselines.EvenSweep(), tracks) == pytest.approx([4 / 7, 3 / 7, 3 / 7])
    # It reads the track only: a first-frame protocol weighs each track once (1 of 2 right).
    assert accuracy(baselines.EvenSweep(), tracks, starts="first_frame") == pytest.approx([1.0, 0.5, 0.5])


def test_the_sweep_fuses_a_repeated_view_once_when_revisits_add_no_evidence():
    """Two frames at 0 and 100 (label 1), f0 = (.6, .4), f1 = (.35, .65). k = 2 sweeps 0, 50 -> 0
    (the lower of a tie), 100: fused twice f0 f0 f1 = (.126, .104) is wrong; once, f0 f1 = (.21, .26), right."""
    dataset = make_dataset([{"positions": [0, 100], "label": 1, "beliefs": [[0.6, 0.4], [0.35, 0.65]]}], n_classes=2)
    tracks = TrackSet.from_dataset(dataset, "left", "test")
    assert even_sweep_views(tracks, torch.tensor([0]), 2).tolist() == [[0, 0, 1]]
    assert accuracy(baselines.EvenSweep(), tracks)[2] == 0.0
    assert accuracy(baselines.EvenSweep(), tracks, revisits="no_evidence")[2] == 1.0
    log_belief, belief = fuse_views(tracks, torch.tensor([[0, 0, 1]]), "no_evidence")
    assert belief[0].tolist() == pytest.approx([0.21 / 0.47, 0.26 / 0.47], abs=1e-6)
    assert log_belief.exp()[0].tolist() == pytest.approx(belief[0].tolist(), abs=1e-6)


def test_a_ceiling_makes_no_moves_and_its_entropy_is_of_the_fused_views(three_class_tracks):
    with pytest.raises(TypeError, match="no moves"):
        baselines.EveryFrame().act(torch.zeros(1, 3), None, torch.Generator())
    evaluation = evaluate(baselines.EveryFrame(), three_class_tracks, EvalConfig(horizon=1))
    fused = np.array([0.02, 0.03, 0.4]) / 0.45  # track 1, every frame
    expected = -(fused * np.log(fused)).sum()
    assert evaluation.entropy[4, 1] == pytest.approx(expected, abs=1e-5)
    assert not catalog.get_entry("every_frame").cheats and catalog.get_entry("oracle").cheats
