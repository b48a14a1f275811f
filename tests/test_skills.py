"""Skills: leg kinematics against MuJoCo, and the common skill interface."""

import json
import math
from functools import partial

import mujoco
import numpy as np
import pytest
import torch

from rsg.skills.base import SkillMeta
from rsg.skills.gait import (
    DEFAULT_PARAMS,
    MAX_LOST,
    PARAM_NAMES,
    PARAM_RANGES,
    STUMBLE_LAG_M,
    GaitSkill,
    decode,
    planned_velocity,
)
from rsg.skills.kinematics import foot_jacobians, foot_positions, leg_angles
from sim import constants as c
from sim.core import SimConfig
from sim.env import QuadrupedEnv
from sim.robot import sensor_slices


def walking_range_angles(n: int, seed: int = 0) -> np.ndarray:
    """Joint angles [n, 4, 3] with the feet below the hips, knees behind."""
    rng = np.random.default_rng(seed)
    return rng.uniform([-0.7, 0.2, -2.4], [0.7, 1.4, -0.95], size=(n, 4, 3))


def test_forward_kinematics_matches_mujoco():
    env = QuadrupedEnv(config=SimConfig(pushes=False))
    env.reset(seed=0)
    rng = np.random.default_rng(0)
    for _ in range(5):
        env.step(rng.uniform(-2, 2, 12).astype(np.float32))
        d = env.data
        mujoco.mj_forward(env.sim.models[0], d)
        feet = d.sensordata[sensor_slices()["foot_pos_body"]].reshape(4, 3)
        q = d.qpos[7:].reshape(4, 3)
        np.testing.assert_allclose(foot_positions(q), feet, atol=1e-9)


def test_inverse_kinematics_inverts_forward_kinematics():
    q = walking_range_angles(2000)
    np.testing.assert_allclose(leg_angles(foot_positions(q)), q, atol=1e-9, rtol=0)


def test_unreachable_feet_give_finite_angles():
    far = np.array([[[0.0, 0.0, -1.0]] * 4])
    assert np.isfinite(leg_angles(far)).all()


def test_jacobian_matches_central_differences():
    q, h = walking_range_angles(3), 1e-6
    expected = np.empty((3, 4, 3, 3))  # d foot_k / d q_kj, the legs independent
    for j in range(3):
        dq = np.zeros(3)
        dq[j] = h
        expected[..., j] = (foot_positions(q + dq) - foot_positions(q - dq)) / (2 * h)
    np.testing.assert_allclose(foot_jacobians(q), expected, atol=1e-8, rtol=0)


def make_skill(**kwargs) -> GaitSkill:
    meta = SkillMeta(id="test", task="Forward Walking", env_class="Indoor Floor",
                     family="locomotion", kind="trot", params=list(DEFAULT_PARAMS))
    return GaitSkill(meta, (0.6, 0.0, 0.0), **kwargs)


def test_decode_maps_unit_box_onto_ranges():
    lo = decode(np.zeros((1, len(PARAM_RANGES))))
    hi = decode(np.ones((1, len(PARAM_RANGES))))
    for name, (a, b) in PARAM_RANGES.items():
        assert lo[name].item() == pytest.approx(a) and hi[name].item() == pytest.approx(b)


def test_skill_interface_shapes_reset_and_determinism():
    skill = make_skill()
    obs = torch.zeros(5, 44)
    obs[:, 2] = -1.0  # upright
    skill.reset(5)
    first = [skill(obs)[0] for _ in range(10)]
    mean, std = skill(obs)
    assert mean.shape == (5, 12) and std.shape == (5, 12) and (std > 0).all()
    skill.reset(5)
    again = [skill(obs)[0] for _ in range(10)]
    for a, b in zip(first, again, strict=True):
        torch.testing.assert_close(a, b)
    skill.reset(5, ids=torch.tensor([1]))
    assert skill.phase[1] == 0 and skill.phase[0] > 0


def test_standing_targets_are_near_the_default_pose():
    skill = make_skill()
    obs = torch.zeros(1, 44)
    obs[:, 2] = -1.0
    skill.command.zero_()
    skill.reset(1)
    q = skill(obs)[0].double() * c.ACTION_SCALE + torch.as_tensor(c.DEFAULT_JOINT_POS)
    assert torch.isfinite(q).all()
    assert (q.reshape(4, 3)[:, 2] < -0.9).all()  # knees bent


def test_stance_forces_share_the_weight_along_gravity():
    from rsg.skills.gait import WEIGHT_N, stance_forces

    slope = 0.3  # nose up on an incline: gravity has a backward component in the trunk frame
    gravity = np.array([[-math.sin(slope), 0.0, -math.cos(slope)]])
    in_stance = np.array([[True, False, False, True]])
    forces = stance_forces(np.array([1.0]), in_stance, gravity)
    half = WEIGHT_N / 2  # two legs carry the weight
    np.testing.assert_allclose(forces[0, 0], half * gravity[0])
    np.testing.assert_allclose(forces[0, 3], half * gravity[0])
    assert np.abs(forces[0, 1]).max() == 0 and np.abs(forces[0, 2]).max() == 0
    level = stance_forces(np.array([0.5]), ~in_stance, np.array([[0.0, 0.0, -1.0]]))
    assert level[0, 1].tolist() == pytest.approx([0.0, 0.0, -0.5 * half])


def test_planned_velocity_by_hand():
    ones = np.ones(1)
    p = {"k_vel_x": ones, "k_vel_y": 0.5 * ones, "k_yaw": ones, "k_position": 2.0 * ones,
         "k_heading": 3.0 * ones}
    cmd = np.array([[0.6, 0.0, 4.0]])
    velocity = np.array([[0.4, 0.2, 3.0]])
    lost = np.array([[0.1, -0.05, 0.5]])
    # vx 0.6 + 1 * 0.2 + 2 * 0.1; vy 0 + 0.5 * -0.2 + 2 * -0.05; wz 4 + 1 + 3 * 0.5 -> 6 (bound)
    np.testing.assert_allclose(planned_velocity(cmd, velocity, lost, p), [[1.0, -0.2, 6.0]])


def test_travel_lost_integrates_the_velocity_error_within_its_bound():
    skill = make_skill()  # commanded 0.6 m/s forward
    obs = torch.zeros(1, 44)
    obs[:, 2] = -1.0  # upright, standing still
    skill.reset(1)
    for _ in range(10):
        skill(obs)
    torch.testing.assert_close(skill.lost, torch.tensor([[10 * c.POLICY_DT_S * 0.6, 0, 0]],
                                                        dtype=torch.float64))
    for _ in range(30):
        skill(obs)
    assert skill.lost[0, 0].item() == pytest.approx(MAX_LOST[0])
    skill.reset(1)
    assert (skill.lost == 0).all()


def with_params(**physical: float) -> GaitSkill:
    """The test skill with some parameters set in physical units."""
    skill = make_skill()
    params = skill.params01.clone()
    for name, value in physical.items():
        lo, hi = PARAM_RANGES[name]
        params[PARAM_NAMES.index(name)] = (value - lo) / (hi - lo)
    skill.set_params(params)
    return skill


def joint_obs(feet: torch.Tensor, gravity: tuple[float, float, float] = (0.0, 0.0, -1.0)
              ) -> torch.Tensor:
    """An observation [1, 44] whose joint angles put the feet [4, 3] where given."""
    obs = torch.zeros(1, 44)
    obs[0, 0:3] = torch.tensor(gravity)
    q = leg_angles(feet.double().numpy()).reshape(12) - np.asarray(c.DEFAULT_JOINT_POS)
    obs[0, 3:15] = torch.from_numpy(q)
    return obs


def feet_after(skill: GaitSkill, first: torch.Tensor, second_feet_shift: torch.Tensor,
               phase: float, lost_x_m: float = 0.0,
               second_gravity: tuple[float, float, float] = (0.0, 0.0, -1.0)) -> torch.Tensor:
    """Planned feet [4, 3] of the second of two steps: the first from ``first``, the second
    with the joints where the first step sent the feet, shifted by ``second_feet_shift``."""
    skill.reset(1)
    skill(first)
    skill.phase[:] = phase
    skill.lost[:, 0] = lost_x_m
    skill(joint_obs(skill.last_feet[0] + second_feet_shift, second_gravity))
    return skill.last_feet[0]


# The trot at phase 0.125: FL and RR (offset 0.5) a quarter into their swing (duty 0.5), so
# sin(pi / 4) of the swing's arc; FR and RL in stance.
QUARTER_SWING_ARC = torch.tensor([math.sqrt(0.5), 0.0, 0.0, math.sqrt(0.5)], dtype=torch.float64)


def test_stumble_lifts_only_a_swing_foot_held_back_past_the_lag():
    upright = joint_obs(torch.tensor([[0.18, -0.13, -0.25]]).repeat(4, 1))
    phase, arc, swing = 0.125, QUARTER_SWING_ARC, 0  # front left swings
    for lag_m, lifted in ((STUMBLE_LAG_M + 0.01, True), (STUMBLE_LAG_M - 0.01, False)):
        shift = torch.zeros(4, 3, dtype=torch.float64)
        shift[:, 0] = -lag_m  # every foot behind where it was sent; only a swing foot counts
        plain = feet_after(make_skill(), upright, shift, phase)
        reflex = feet_after(with_params(stumble_lift_m=0.1), upright, shift, phase)
        extra = reflex[:, 2] - plain[:, 2]
        expected = torch.zeros(4, dtype=torch.float64)
        if lifted:
            expected = torch.where(arc > 0, 0.1 * arc.clamp(min=0.5), 0.0)
        torch.testing.assert_close(extra, expected)
        assert (extra[swing] > 0.07) == lifted
        torch.testing.assert_close(reflex[:, :2], plain[:, :2])


def test_stall_lift_raises_every_swing_when_the_travel_lost_is_full():
    upright = joint_obs(torch.tensor([[0.18, -0.13, -0.25]]).repeat(4, 1))
    phase, arc, none = 0.125, QUARTER_SWING_ARC, torch.zeros(4, 3, dtype=torch.float64)
    for lost_m, held in ((MAX_LOST[0], 1.0), (0.75 * MAX_LOST[0], 0.5),
                         (0.4 * MAX_LOST[0], 0.0)):
        plain = feet_after(make_skill(), upright, none, phase, lost_m)
        reflex = feet_after(with_params(stall_lift_m=0.08), upright, none, phase, lost_m)
        # the step adds 0.6 m/s * 0.02 s of travel lost before it is read (bounded)
        lost_now = min(lost_m + 0.6 * c.POLICY_DT_S, MAX_LOST[0]) / MAX_LOST[0]
        share = min(max((lost_now - 0.5) / 0.5, 0.0), 1.0)
        assert share == pytest.approx(held, abs=0.09)
        torch.testing.assert_close(reflex[:, 2] - plain[:, 2], 0.08 * share * arc)


def test_sway_feedback_acts_on_the_roll_away_from_the_low_passed_ground():
    from rsg.skills.gait import SLOPE_FILTER
    from rsg.skills.kinematics import SIDE

    upright = joint_obs(torch.tensor([[0.18, -0.13, -0.25]]).repeat(4, 1))
    roll = 0.1
    rolled = (0.0, -math.sin(roll), -math.cos(roll))
    none = torch.zeros(4, 3, dtype=torch.float64)
    plain = feet_after(make_skill(), upright, none, 0.0, second_gravity=rolled)
    sway = feet_after(with_params(k_roll_sway=0.3), upright, none, 0.0, second_gravity=rolled)
    ground = torch.tensor([0.0, 0.0, -1.0]) + SLOPE_FILTER * (torch.tensor(rolled)
                                                              - torch.tensor([0.0, 0.0, -1.0]))
    ground_roll = math.atan2(-ground[1].item(), -ground[2].item())  # 0.005 rad: the slope so far
    expected = torch.from_numpy(0.3 * (roll - ground_roll) * SIDE)
    torch.testing.assert_close(sway[:, 2] - plain[:, 2], expected)


def test_residual_changes_nothing_until_trained():
    plain, residual = make_skill(), make_skill(residual=True)
    obs = torch.randn(4, 44)
    plain.reset(4)
    residual.reset(4)
    torch.testing.assert_close(plain(obs)[0], residual(obs)[0])
    assert sum(p.numel() for p in residual.residual.parameters()) > 0


def test_short_cma_es_run_improves_the_return():
    from rsg.skills.tune import TuneConfig, episode_returns, tune
    from sim.terrain import get_env_class

    skill = make_skill()
    poor = np.array(DEFAULT_PARAMS)
    for name in ("k_vel_x", "k_position", "stride_gain"):  # no velocity feedback: lags
        poor[list(PARAM_RANGES).index(name)] = 0.0
    skill.set_params(torch.from_numpy(poor))
    floor = [get_env_class("Indoor Floor").midpoint()]
    terms = ("lin_vel_tracking", "ang_vel_tracking")
    config = TuneConfig(generations=6, popsize=8, episode_s=2.0, sigma0=0.2, terms=terms, seed=5)
    before = episode_returns(skill, poor[None], floor, 2.0, seed=5, terms=terms)
    result = tune(skill, floor, config, progress=False, keep=3)
    after = episode_returns(skill, result.best[None], floor, 2.0, seed=5, terms=terms)
    assert result.history == sorted(result.history)
    assert result.best_return == result.history[-1]
    assert result.ranked.shape == (3, len(PARAM_RANGES))
    np.testing.assert_array_equal(result.ranked[0], result.best)
    assert after[0] > before[0] + 0.5, (before, after)


def test_library_round_trip_and_checksum(tmp_path):
    from rsg.skills.library import LibraryError, SkillLibrary

    library = SkillLibrary(tmp_path / "lib")
    skill = make_skill(residual=True)
    with torch.no_grad():
        skill.residual.net[-1].bias.fill_(0.25)
    contexts = np.arange(300, dtype=np.float64).reshape(100, 3)
    library.add(skill, extra={"env_contexts": contexts})
    library.add(make_skill())  # same id: replaces the record
    library.add(skill, extra={"env_contexts": contexts})
    reopened = SkillLibrary(tmp_path / "lib")
    assert reopened.ids == ["test"] and len(reopened) == 1
    loaded = reopened.load("test")
    obs = torch.randn(3, 44)
    loaded.reset(3)
    skill.reset(3)
    torch.testing.assert_close(loaded(obs)[0], skill(obs)[0])
    np.testing.assert_array_equal(reopened.arrays("test")["env_contexts"], contexts)

    path = tmp_path / "lib" / reopened.record("test").file
    path.write_bytes(path.read_bytes()[:-10] + b"0123456789")
    with pytest.raises(LibraryError, match="checksum"):
        SkillLibrary(tmp_path / "lib").load("test")
    (tmp_path / "lib" / "manifest.json").write_text("{broken")
    with pytest.raises(LibraryError, match="not a valid skill manifest"):
        SkillLibrary(tmp_path / "lib")


@pytest.mark.parametrize("file", ["../../victim.npz", "/tmp/victim.npz", "skills/../x.npz",
                                  "skills/sub/x.npz", "skills\\..\\x.npz", "skills/x.txt"])
def test_a_manifest_naming_a_file_outside_the_library_is_refused(tmp_path, file):
    import hashlib
    import json

    from rsg.skills.library import LibraryError, SkillLibrary

    victim = tmp_path / "victim.npz"
    victim.write_bytes(b"not the library's")
    library = SkillLibrary(tmp_path / "a" / "lib")
    library.add(make_skill())
    manifest = json.loads((library.root / "manifest.json").read_text())
    manifest["skills"][0]["file"] = file
    manifest["skills"][0]["sha256"] = hashlib.sha256(victim.read_bytes()).hexdigest()
    (library.root / "manifest.json").write_text(json.dumps(manifest))
    with pytest.raises(LibraryError, match=r"a skill.s file must be skills/<name>\.npz"):
        SkillLibrary(library.root)
    assert victim.read_bytes() == b"not the library's"  # read by nobody, deleted by nobody


def test_a_skill_of_another_parameter_count_is_refused(tmp_path):
    from rsg.skills.library import LibraryError, SkillLibrary

    library = SkillLibrary(tmp_path / "lib")
    library.add(make_skill())
    manifest = tmp_path / "lib" / "manifest.json"
    record = json.loads(manifest.read_text())
    record["skills"][0]["meta"]["params"] = record["skills"][0]["meta"]["params"][:16]
    manifest.write_text(json.dumps(record))  # as written before k_heading and k_position
    with pytest.raises(LibraryError, match=r"16 parameters, a GaitSkill has 21.*rebuild"):
        SkillLibrary(tmp_path / "lib").load("test")


def rewrite_skill_file(library, arrays: dict | None = None, raw: bytes | None = None) -> None:
    """Replace the library's one skill file by ``arrays`` (saved) or ``raw`` bytes, the
    manifest's checksum set to match, as a damaged or hostile library would be."""
    import hashlib
    import io

    if raw is None:
        buffer = io.BytesIO()
        np.savez(buffer, **arrays)
        raw = buffer.getvalue()
    path = library.root / library.manifest.skills[0].file
    path.write_bytes(raw)
    manifest = json.loads((library.root / "manifest.json").read_text())
    manifest["skills"][0]["sha256"] = hashlib.sha256(raw).hexdigest()
    (library.root / "manifest.json").write_text(json.dumps(manifest))


def test_damaged_skill_files_are_named_by_load_and_by_verify(tmp_path, capsys):
    from rsg.cli import main
    from rsg.skills.library import LibraryError, SkillLibrary

    library = SkillLibrary(tmp_path / "lib")
    library.add(make_skill())
    good = library.arrays("test")
    assert SkillLibrary(library.root).verify() == []
    assert main(["library", "verify", "--path", str(library.root)]) == 0
    assert capsys.readouterr().out == f"1 of 1 skill files good in {library.root}\n"
    truncated = (library.root / library.manifest.skills[0].file).read_bytes()[:200]
    wrong_shape = {**good, "state/params01": np.zeros((3, 5), np.float32)}
    damages = [({"raw": truncated}, "not a readable skill file"),
               ({"arrays": wrong_shape}, "tensors that do not fit a locomotion skill")]
    for damage, message in damages:
        rewrite_skill_file(library, **damage)
        with pytest.raises(LibraryError, match=message):
            SkillLibrary(library.root).load("test")
        (problem,) = SkillLibrary(library.root).verify()
        assert message in problem
        assert main(["library", "verify", "--path", str(library.root)]) == 2
        out = capsys.readouterr().out.splitlines()
        assert message in out[0] and out[1] == f"0 of 1 skill files good in {library.root}"


def test_a_manifest_listing_a_skill_twice_is_refused(tmp_path):
    from rsg.skills.library import LibraryError, SkillLibrary

    library = SkillLibrary(tmp_path / "lib")
    library.add(make_skill())
    manifest = json.loads((library.root / "manifest.json").read_text())
    manifest["skills"].append(manifest["skills"][0])
    (library.root / "manifest.json").write_text(json.dumps(manifest))
    with pytest.raises(LibraryError, match="skill 'test' is listed twice"):
        SkillLibrary(library.root)


def gravity_at_roll(roll: float) -> torch.Tensor:
    """A [1, 44] observation with only the projected gravity of a trunk rolled ``roll``."""
    obs = torch.zeros(1, 44)
    obs[:, 1], obs[:, 2] = -np.sin(roll), -np.cos(roll)
    return obs


def joint_targets(action: torch.Tensor) -> torch.Tensor:
    return (action.double() * c.ACTION_SCALE + torch.as_tensor(c.DEFAULT_JOINT_POS)).reshape(4, 3)


def test_roll_targets_blend_the_quarter_poses_of_the_leading_and_trailing_legs():
    from rsg.skills.motion import ROLL_RANGES, roll_targets

    names = list(ROLL_RANGES)
    params = torch.full((1, len(names)), 0.5, dtype=torch.float64)
    for k, name in enumerate(names):
        if name.startswith("belly_lead"):
            params[0, k] = 0.0
        if name.startswith("belly_trail"):
            params[0, k] = 1.0
    lo = torch.tensor([ROLL_RANGES[f"belly_lead_{j}"][0] for j in c.LEG_JOINTS])
    hi = torch.tensor([ROLL_RANGES[f"belly_lead_{j}"][1] for j in c.LEG_JOINTS])
    mid = (lo + hi) / 2
    left_leads = torch.tensor([-1.0], dtype=torch.float64)  # left side goes down first
    q = roll_targets(params, torch.zeros(1, dtype=torch.float64), left_leads).reshape(4, 3)
    mirror = torch.tensor([-1.0, 1.0, 1.0], dtype=torch.float64)  # right hips mirrored
    torch.testing.assert_close(q[0], lo.double())  # front left: leading, belly pose
    torch.testing.assert_close(q[1], hi.double() * mirror)  # front right: trailing
    # An eighth of a turn on (roll -pi/4 for the left side going down): halfway to the
    # lead-down pose, whose parameters are all 0.5.
    q = roll_targets(params, torch.tensor([-np.pi / 4], dtype=torch.float64), left_leads)
    torch.testing.assert_close(q.reshape(4, 3)[0], ((lo + mid) / 2).double())


def test_roll_leads_with_the_side_it_lies_on_and_standup_rolls_until_level():
    from rsg.skills.motion import (
        ROLL_DEFAULT_PARAMS,
        STANDUP_DEFAULT_PARAMS,
        STANDUP_RANGES,
        RollSkill,
        StandupSkill,
        roll_targets,
    )

    roll = RollSkill(SkillMeta(id="r", task="Roll", env_class="Indoor Floor", family="roll",
                               kind="roll", params=list(ROLL_DEFAULT_PARAMS)))
    roll.reset(1)
    right_down = gravity_at_roll(1.2)
    expected = roll_targets(torch.tensor([ROLL_DEFAULT_PARAMS], dtype=torch.float64),
                            torch.tensor([1.2], dtype=torch.float64),
                            torch.tensor([1.0], dtype=torch.float64))
    torch.testing.assert_close(joint_targets(roll(right_down)[0]), expected.reshape(4, 3),
                               atol=1e-6, rtol=0)
    assert roll.direction.item() == 1.0  # right side down: the right side leads
    roll(gravity_at_roll(-0.5))
    assert roll.direction.item() == 1.0  # kept for the episode

    params = [0.0] * 3 + list(STANDUP_DEFAULT_PARAMS[3:])  # fold 0.1 s, rise 0.3 s, level 0.3
    assert len(params) == len(STANDUP_RANGES)
    up = StandupSkill(SkillMeta(id="up", task="Standup", env_class="Indoor Floor",
                                family="standup", kind="standup", params=params))
    up.reset(1)
    for _ in range(25):  # 0.5 s > fold + rise
        action = up(gravity_at_roll(0.0))[0]
    torch.testing.assert_close(action, torch.zeros(1, 12))  # the default pose
    torch.testing.assert_close(joint_targets(up(right_down)[0]), expected.reshape(4, 3),
                               atol=1e-6, rtol=0)
    assert up.rise.item() == 0.0  # rising starts over once level again
    for _ in range(55):  # held on its right side: the roll stalls and reverses after 1 s
        up(right_down)
    assert up.direction.item() == -1.0


def test_stall_reversal_flips_a_roll_that_has_not_turned_for_a_second():
    from rsg.skills.motion import stall_reversal

    t = partial(torch.tensor, dtype=torch.float64)
    # Robot 0 turned 0.35 rad from its anchor: the watch restarts there. Robot 1 turned
    # 3.0 -> -3.0, 0.28 rad the short way round (< 0.3): still stalled, 0.92 s. Robot 2 is
    # stalled 0.99 + 0.02 > 1 s: it reverses and its watch restarts.
    direction, anchor, stalled = stall_reversal(
        t([1.0, 1.0, -1.0]), t([0.35, -3.0, 0.1]), t([0.0, 3.0, 0.0]), t([0.5, 0.9, 0.99]),
        0.02)
    torch.testing.assert_close(direction, t([1.0, 1.0, 1.0]))
    torch.testing.assert_close(anchor, t([0.35, 3.0, 0.0]))
    torch.testing.assert_close(stalled, t([0.0, 0.92, 0.0]))


@pytest.mark.parametrize("task, pose", [("Roll", "belly"), ("Roll", "back"),
                                        ("Standup", "back"), ("Standup", "side")])
def test_roll_turns_and_standup_stands_in_mujoco(task, pose):
    from rsg.skills.collect import make_skill
    from rsg.skills.rollout import act, roll_change, skill_sim, standing
    from sim.state import roll_pitch
    from sim.terrain import get_env_class

    skill = make_skill(task, "Indoor Floor")
    sim = skill_sim(skill, get_env_class("Indoor Floor").midpoint(), 1, seed=3)
    sim.reset(np.arange(1), np.random.default_rng(3), init_pose=pose)
    skill.reset(1)
    prev = turned = float(roll_pitch(sim.state.projected_gravity)[0, 0])
    start, stood = turned, False
    for _ in range(150):  # 3 s
        act(skill, sim)
        now = float(roll_pitch(sim.state.projected_gravity)[0, 0])
        turned += roll_change(prev, now)
        prev = now
        stood |= bool(standing(sim.state)[0])
    if task == "Roll":
        assert abs(turned - start) > 2 * np.pi  # at least one full turn in 3 s
    else:
        assert stood


def test_tracking_error_by_hand():
    from rsg.skills.rollout import tracking_error

    # planar: |(0.5, 0.1) - (0.6, 0)| / 0.6 = sqrt(0.02) / 0.6
    assert tracking_error(np.array([0.5, 0.1, 0.3]), np.array([0.6, 0.0, 0.0])) == (
        pytest.approx(np.sqrt(0.02) / 0.6))
    # planar and yaw: the larger, here the yaw's |-0.2 + 0.4| / 0.4
    both = tracking_error(np.array([[0.4, 0.0, -0.2], [0.2, 0.0, -0.4]]),
                          np.array([0.4, 0.0, -0.4]))
    np.testing.assert_allclose(both, [0.5, 0.5])
    assert tracking_error(np.array([1.0, 1.0, 1.0]), np.zeros(3)) == 0.0  # nothing commanded


def test_episode_stats_of_a_walk_on_the_floor():
    from rsg.skills.rollout import tracking_error
    from rsg.skills.tune import episode_returns, episode_stats
    from sim.terrain import get_env_class

    skill = make_skill()
    params = np.stack([np.array(DEFAULT_PARAMS), np.array(DEFAULT_PARAMS)])
    floor = [get_env_class("Indoor Floor").midpoint()]
    stats = episode_stats(skill, params, floor, 3.0, seed=3)
    assert stats.velocity.shape == (2, 3) and stats.falls.tolist() == [0, 0]
    np.testing.assert_allclose(stats.velocity[0], stats.velocity[1])  # common random numbers
    error = tracking_error(stats.velocity, np.array([0.6, 0.0, 0.0]))
    assert error[0] < 0.25
    np.testing.assert_allclose(stats.tracking, 1.0 - error)  # no fall: 1 - the error
    np.testing.assert_allclose(stats.returns, episode_returns(skill, params, floor, 3.0, 3))


def test_a_task_is_measured_as_the_report_judges_it():
    from rsg.skills.tune import task_measure
    from sim.tasks import get_task

    measures = {name: task_measure(get_task(name)) for name in (
        "Forward Walking", "Spin Clockwise", "Jump Forward", "Jump Left", "Jump in Place",
        "Roll", "Standup")}
    assert measures == {"Forward Walking": "tracking", "Spin Clockwise": "tracking",
                        "Jump Forward": "jump_travel", "Jump Left": "jump_travel",
                        "Jump in Place": "airborne_s", "Roll": "roll_turns",
                        "Standup": "standing_at_end"}


def test_episode_stats_count_the_roll_made_and_the_time_stood():
    from rsg.skills.collect import make_skill
    from rsg.skills.tune import ROLL_TURNS_CAP, TuneConfig, episode_stats, fitness
    from sim.terrain import get_env_class

    floor = [get_env_class("Indoor Floor").midpoint()]
    roll = make_skill("Roll", "Indoor Floor")
    rolled = episode_stats(roll, roll.params01.numpy()[None], floor, 3.0, seed=3)
    assert 1.0 <= rolled.roll_turns[0] <= ROLL_TURNS_CAP  # the default rolls a turn in 3 s
    assert rolled.standing_s[0] == 0.0
    rise = make_skill("Standup", "Indoor Floor")
    config = TuneConfig(episode_s=3.0, seed=3, fitness="standing_s")
    stood = fitness(rise, rise.params01.numpy()[None], floor, config)
    assert 1.0 < stood[0] < 3.0  # up within 2 s, and it stays up
    stats = episode_stats(rise, rise.params01.numpy()[None], floor, 3.0, seed=3)
    assert stats.standing_at_end.tolist() == [1.0] and rolled.standing_at_end.tolist() == [0.0]


def test_a_jump_leaning_its_feet_right_travels_left():
    from rsg.skills.collect import make_skill
    from rsg.skills.motion import JUMP_DEFAULT_PARAMS, JUMP_RANGES
    from rsg.skills.rollout import act, skill_sim
    from sim.terrain import get_env_class

    jump = make_skill("Jump Left", "Indoor Floor", list(JUMP_DEFAULT_PARAMS))
    params = np.repeat(jump.params01.numpy()[None], 3, axis=0)
    params[:, list(JUMP_RANGES).index("push_hip")] = [0.25, 0.5, 0.75]  # -0.4, 0, +0.4 rad
    jump.set_params(torch.from_numpy(params))
    sim = skill_sim(jump, get_env_class("Indoor Floor").midpoint(), 3, seed=3)
    start = sim.state.base_pos[:, 1].copy()
    for _ in range(150):  # 3 s: two jumps
        act(jump, sim)
    left_m = sim.state.base_pos[:, 1] - start
    assert left_m[0] > 0.07 and left_m[2] < -0.07  # feet to the right push the trunk left
    assert abs(left_m[1]) < 0.05


@pytest.mark.parametrize(("tasks", "env_class"), [
    (("Forward Walking", "Sidestep Left", "Spin Clockwise"), "Grassland"),
    (("Jump Forward", "Jump Left", "Jump in Place"), "Indoor Floor"),
])
def test_stacked_skills_act_as_each_skill_alone(tasks, env_class):
    from rsg.skills.base import stack_skills
    from rsg.skills.collect import make_skill
    from rsg.skills.rollout import skill_sim
    from sim.terrain import get_env_class

    skills = [make_skill(t, env_class) for t in tasks]
    alone = [make_skill(t, env_class) for t in tasks]
    stacked = stack_skills(skills)
    sim = skill_sim(skills[0], get_env_class(env_class).midpoint(), 3, seed=0)
    sim.reset(np.arange(3), np.random.default_rng(0))
    stacked.reset(3)
    for skill in alone:
        skill.reset(1)
    for _ in range(50):  # one second: the clocks, filters and integrals advance per robot
        obs = torch.from_numpy(sim.obs.astype(np.float32))
        with torch.no_grad():
            together = stacked(obs)[0]
            each = torch.cat([s(obs[i: i + 1])[0] for i, s in enumerate(alone)])
        torch.testing.assert_close(together, each, atol=1e-5, rtol=0)
        sim.step(together.numpy())
    assert skills[0].params01.ndim == 1  # the skills stacked are left as they were


def test_only_skills_of_one_type_and_kind_stack():
    from rsg.skills.base import stack_skills
    from rsg.skills.collect import make_skill

    walk = make_skill("Forward Walking", "Grassland")
    for other in (make_skill("Pace", "Grassland"), make_skill("Jump Forward", "Grassland")):
        with pytest.raises(ValueError, match="stackable skills of one type and kind"):
            stack_skills([walk, other])


def test_tilt_feedback_is_the_gains_times_the_measured_pitch_and_roll():
    from rsg.skills.motion import tilt_feedback

    # nose 0.2 rad down, level: g = (sin 0.2, 0, -cos 0.2); right side 0.3 rad down, level
    # pitch: g = (0, -sin 0.3, -cos 0.3)
    obs = torch.tensor([[np.sin(0.2), 0.0, -np.cos(0.2)],
                        [0.0, -np.sin(0.3), -np.cos(0.3)]])
    d_thigh, d_lean = tilt_feedback(obs, torch.tensor([1.5, -1.0]), torch.tensor([0.5, 2.0]))
    np.testing.assert_allclose(d_thigh.numpy(), [1.5 * 0.2, 0.0], atol=1e-6)
    np.testing.assert_allclose(d_lean.numpy(), [0.0, 2.0 * 0.3], atol=1e-6)
