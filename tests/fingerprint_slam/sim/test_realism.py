"""The realism settings: each shows its effect in the data; the clean preset is today's world."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest
from matplotlib.colors import hsv_to_rgb, rgb_to_hsv

from bayesprog.errors import DomainError
from fingerprint_slam.mission.config import (
    ConfigError,
    ExplorationConfig,
    MissionConfig,
    config_from_dict,
    config_to_toml,
    load_config,
)
from fingerprint_slam.mission.run import mission_setup
from fingerprint_slam.place.model import resolve_place_model
from fingerprint_slam.sensors import Odometry
from fingerprint_slam.sim.camera import CameraConfig, render_columns, render_panorama
from fingerprint_slam.sim.clutter import add_clutter, connected_regions
from fingerprint_slam.sim.crowd import Crowd, is_person, walkable, with_people
from fingerprint_slam.sim.drive import drive, odometry_readings
from fingerprint_slam.sim.exploration import region_targets
from fingerprint_slam.sim.geometry import compile_world
from fingerprint_slam.sim.lidar import LaserConfig, laser_bearings, simulate_scan, true_ranges
from fingerprint_slam.sim.planning import Planner, free_space_grid, resample_path
from fingerprint_slam.sim.realism import (
    REALISM_PRESETS,
    Lighting,
    RealismConfig,
    SlippingOdometry,
    draw_lighting,
    realism_odometry,
    shift_lighting,
    slip_wheels,
)
from fingerprint_slam.sim.world_file import load_world, parse_world

# ------------------------------------------------------------------ clean = today's world


def _todays_sense(geometry):
    """The mission's sensors as they were before the realism settings."""
    def sense(pose, rng):
        return simulate_scan(geometry, pose, rng=rng), render_panorama(geometry, pose, rng=rng)
    return sense


def test_the_clean_preset_senses_and_drives_exactly_as_the_bare_simulator():
    # the doors as built: what the bare simulator senses (the mission maps with them open)
    setup = mission_setup(MissionConfig(realism=REALISM_PRESETS["clean"],
                                        exploration=ExplorationConfig(doors="as-built")))
    world = load_world("office")
    assert setup.world == world and type(setup.odometry) is Odometry
    old = compile_world(world)
    for name in ("start", "end", "zlo", "zhi", "rgb", "kind", "element"):
        assert np.array_equal(getattr(setup.geometry, name), getattr(old, name))
    a, b = setup.targets["corridor-a-west"], setup.targets["crossing-centre"]
    poses = resample_path(setup.planner.path(a, b), 0.15)[:25]
    model = resolve_place_model("fingerprint", {})
    runs = []
    for sense in (_todays_sense(old), None):
        rng = np.random.default_rng(5)
        sense = sense or setup.drive_sense(rng)
        runs.append(drive(setup.world, [poses[:12], poses[12:]], sense, model, Odometry(), rng))
    new, today = runs[1], runs[0]
    assert np.array_equal(new.odometry, today.odometry)
    assert new.labels == today.labels and new.kidnapped == today.kidnapped
    assert all(x == y
               for x, y in zip(new.descriptors, today.descriptors, strict=True))


def test_people_lighting_and_slip_leave_the_missions_own_draws_as_they_were():
    """Each effect draws from its own stream of the seed: the mission's generator (paths,
    sensor noise, eq. 2.2) ends a drive in the same state with the effect on or off."""
    model = resolve_place_model("fingerprint", {})
    states = []
    for realism in (RealismConfig.clean(), replace(RealismConfig.clean(), people_density=3.0),
                    replace(RealismConfig.clean(), brightness_sigma=0.2),
                    replace(RealismConfig.clean(), slip_probability=0.5, slip_sigma=0.3)):
        setup = mission_setup(MissionConfig(realism=realism))
        a, b = setup.targets["corridor-a-west"], setup.targets["crossing-centre"]
        poses = resample_path(setup.planner.path(a, b), 0.15)[:15]
        rng = np.random.default_rng(6)
        d = drive(setup.world, [poses], setup.drive_sense(), model, setup.odometry, rng)
        states.append((rng.bit_generator.state, d))
    assert all(state == states[0][0] for state, _ in states)
    assert not np.array_equal(states[3][1].odometry, states[0][1].odometry)


def test_the_default_mission_is_realistic_and_its_static_world_holds_no_people():
    setup = mission_setup(MissionConfig())
    assert setup.realism == REALISM_PRESETS["realistic"] == MissionConfig().realism
    assert isinstance(setup.odometry, SlippingOdometry)
    assert len(setup.world.furniture) > len(load_world("office").furniture)
    assert not any(name.startswith("people[") for name in setup.geometry.elements)
    rng = np.random.default_rng(3)
    pose = np.array([*setup.targets["corridor-a-west"], 0.0])
    sense = setup.drive_sense(rng)
    start = sense.crowd.xy
    assert len(start) > 0
    step = np.array([0.15, 0.0, 0.0])
    scans = [sense(pose + k * step, rng)[0] for k in range(2)]
    # the people walked between the two steps (0.5 s at the robot's 0.3 m/s)
    moved = np.hypot(*(sense.crowd.xy - start).T)
    assert np.median(moved) == pytest.approx(0.5 * sense.config.person_speed_m_s, rel=0.05)
    static = setup.sense(pose + step, rng)[0]
    # people only ever shorten beams (beyond the 5 mm range noise)
    assert np.mean(static.ranges >= scans[1].ranges - 0.03) > 0.99
    again = setup.drive_sense(rng)
    # each drive draws its own people and lighting
    assert again.lighting != sense.lighting
    assert not np.allclose(again.crowd.xy[:3], sense.crowd.xy[:3])


# ------------------------------------------------------------------ people


def _hall(size: float = 16.0):
    poly = [[0, 0], [size, 0], [size, size], [0, size], [0, 0]]
    world = parse_world({"name": "hall", "walls": [{"id": "w", "polygon": poly}],
                         "regions": [{"id": "hall", "kind": "hallway", "polygon": poly}]})
    geometry = compile_world(world)
    return world, geometry, free_space_grid(world, geometry)


def test_people_cut_laser_beams_at_the_rate_their_density_predicts():
    """A Poisson-like crowd of density λ (m⁻²) and mean width w hides a beam of free length
    L with probability 1 − exp(−λ w L); measured over 150 crowds in a 16 m hall."""
    _, geometry, space = _hall()
    config = LaserConfig()
    bearings = laser_bearings(config)
    rng = np.random.default_rng(0)
    diameter, density = 0.35, 4.0
    width = 8 * 0.5 * diameter * math.sin(math.pi / 8) * 2 / math.pi  # mean width of an octagon
    hit, expected, camera_hit = [], [], []
    for _ in range(150):
        pose = np.array([*rng.uniform(4.0, 12.0, 2), rng.uniform(-math.pi, math.pi)])
        crowd = Crowd.draw(space, density, diameter, 1.7, rng)
        lam = len(crowd.xy) / crowd.walkable_area
        bare, _ = true_ranges(geometry, pose, bearings, config.height)
        seen = with_people(geometry, crowd)
        dist, segment = true_ranges(seen, pose, bearings, config.height)
        hit.append(np.mean(is_person(seen, segment) & (dist < config.max_range)))
        free = np.maximum(np.minimum(bare, config.max_range) - (0.5 * diameter + 0.05), 0.0)
        expected.append(np.mean(1.0 - np.exp(-lam * width * free)))
        _, ids, _ = render_columns(seen, pose, bearings[::4], CameraConfig(layers=6))
        camera_hit.append(is_person(seen, ids[CameraConfig().height // 2]).mean())
    measured, predicted = float(np.mean(hit)), float(np.mean(expected))
    assert predicted > 0.05
    assert measured == pytest.approx(predicted, rel=0.15)
    # the camera's horizon row is hidden where the laser is (people are taller than both)
    assert float(np.mean(camera_hit)) == pytest.approx(measured, abs=0.03)


def test_people_walk_on_the_free_floor_and_keep_clear_of_the_robot():
    _, _, space = _hall()
    rng = np.random.default_rng(1)
    crowd = Crowd.draw(space, 5.0, 0.35, 1.7, rng)
    mask = walkable(space, 0.5 * 0.35 + 0.05)
    robot = np.array([8.0, 8.0])
    moved = crowd
    for _ in range(50):
        moved = moved.walk(0.5, 1.0, robot, 0.6, rng)
        cols = np.rint((moved.xy[:, 0] - space.x0) / space.resolution).astype(int)
        rows = np.rint((moved.xy[:, 1] - space.y0) / space.resolution).astype(int)
        assert mask[rows, cols].all()
        shown = moved.xy[moved.visible]
        assert (np.hypot(*(shown - robot).T) >= 0.6 - 1e-9).all()
    travelled = np.hypot(*(moved.xy - crowd.xy).T)
    assert np.median(travelled) > 2.0  # 25 s of walking at 1 m/s, turning at the walls


# ------------------------------------------------------------------ clutter


@pytest.fixture(scope="module")
def office_clutter():
    world = load_world("office")
    return world, add_clutter(world, 0.12, 0.08, np.random.default_rng(4))


def test_clutter_is_placed_at_its_density_without_blocking_doors_or_passages(office_clutter):
    world, cluttered = office_clutter
    extra = cluttered.furniture[len(world.furniture):]
    rooms = [r for r in world.regions if r.kind == "room"]
    room_area = sum(abs(_area(r.polygon)) for r in rooms)
    room_ids = {r.id for r in rooms}
    in_rooms = [f for f in extra if f.id.split("-", 1)[1].rsplit("-", 1)[0] in room_ids]
    # every room gets its share (less what does not fit beside the desk and cabinet)
    assert 0.6 * 0.12 * room_area <= len(in_rooms) <= 0.12 * room_area + len(rooms)
    assert len(extra) > len(in_rooms)  # corridors too
    doors = np.array([[(d.start[0] + d.end[0]) / 2, (d.start[1] + d.end[1]) / 2]
                      for d in world.doors])
    for box in extra:
        assert np.hypot(*(doors - box.center).T).min() >= 1.0
    assert sorted(map(sorted, connected_regions(cluttered))) == \
        sorted(map(sorted, connected_regions(world)))
    geometry = compile_world(cluttered)
    space = free_space_grid(cluttered, geometry)
    planner = Planner(space)
    targets = region_targets(space)
    start = targets["corridor-a-west"]
    for name in ("crossing-north", "hall-east", "corridor-d", "corner-south"):
        assert len(planner.path(start, targets[name])) > 2


def _area(polygon) -> float:
    p = np.asarray(polygon, dtype=float)
    return 0.5 * float(np.sum(p[:-1, 0] * p[1:, 1] - p[1:, 0] * p[:-1, 1]))


def test_clutter_gives_laser_returns_and_panorama_columns_inside_rooms(office_clutter):
    world, cluttered = office_clutter
    bare, full = compile_world(world), compile_world(cluttered)
    clutter = np.array([not any(e == f'furniture["{f.id}"]' for f in world.furniture)
                        and e.startswith("furniture[") for e in full.elements])
    space = free_space_grid(cluttered, full)
    targets = region_targets(space)
    bearings = laser_bearings(LaserConfig())
    laser, camera, shorter = [], [], []
    for region in world.regions:
        if region.kind != "room" or region.id not in targets:
            continue
        pose = np.array([*targets[region.id], 0.0])
        d_bare, _ = true_ranges(bare, pose, bearings, 0.35)
        d_full, seg = true_ranges(full, pose, bearings, 0.35)
        laser.append(clutter[full.element[seg[seg >= 0]]].mean())
        shorter.append(np.mean(d_full < d_bare - 0.05))
        _, ids, _ = render_columns(full, pose, bearings[::2], CameraConfig(layers=6))
        # the share of columns in which some clutter is seen
        camera.append(np.mean([clutter[full.element[c[c >= 0]]].any() for c in ids.T]))
    assert len(laser) >= 5
    assert np.mean(laser) > 0.08 and np.mean(shorter) > 0.08
    assert np.mean(camera) > 0.08


# ------------------------------------------------------------------ lighting


def test_a_lighting_shift_moves_the_panoramas_hue_saturation_and_brightness():
    world = load_world("office")
    geometry = compile_world(world)
    image = render_panorama(geometry, np.array([20.0, 11.5, 0.3]), CameraConfig())
    lighting = Lighting(hue=math.radians(20.0), saturation=-0.2, brightness=-0.25)
    before = rgb_to_hsv(image.pixels)
    after = rgb_to_hsv(shift_lighting(image.pixels, lighting))
    coloured = before[..., 1] > 0.2
    turn = np.angle(np.mean(np.exp(2j * np.pi * (after[..., 0] - before[..., 0])[coloured])))
    assert math.degrees(turn) == pytest.approx(20.0, abs=0.5)
    assert after[..., 1].mean() / before[..., 1].mean() == pytest.approx(0.8, abs=0.01)
    assert after[..., 2].mean() / before[..., 2].mean() == pytest.approx(0.75, abs=0.01)


def test_the_lighting_kernel_equals_matplotlibs_conversions():
    rng = np.random.default_rng(4)
    pixels = rng.uniform(-0.1, 1.1, (3000, 3))
    # greys, ties between channels and the hue's wrap-around, where the sextants meet
    pixels[:300] = pixels[:300, :1]
    pixels[300:600, 2] = pixels[300:600, 1]
    pixels[600:900, 0] = pixels[600:900, 2]
    for lighting in (Lighting(hue=math.radians(-170.0), saturation=0.4, brightness=-0.3),
                     Lighting(hue=math.radians(35.0), saturation=-0.9, brightness=0.5)):
        hsv = rgb_to_hsv(np.clip(pixels, 0.0, 1.0))
        hsv[:, 0] = (hsv[:, 0] + lighting.hue / (2.0 * math.pi)) % 1.0
        hsv[:, 1] = np.clip(hsv[:, 1] * (1.0 + lighting.saturation), 0.0, 1.0)
        hsv[:, 2] = np.clip(hsv[:, 2] * (1.0 + lighting.brightness), 0.0, 1.0)
        np.testing.assert_allclose(shift_lighting(pixels, lighting), hsv_to_rgb(hsv),
                                   atol=1e-12)


def test_lighting_draws_have_the_stated_spread_and_none_in_the_clean_preset():
    config = RealismConfig(hue_sigma_deg=6.0, saturation_sigma=0.1, brightness_sigma=0.15)
    rng = np.random.default_rng(2)
    draws = [draw_lighting(config, rng) for _ in range(4000)]
    assert np.degrees(np.std([d.hue for d in draws])) == pytest.approx(6.0, rel=0.05)
    assert np.std([d.saturation for d in draws]) == pytest.approx(0.1, rel=0.05)
    assert np.std([d.brightness for d in draws]) == pytest.approx(0.15, rel=0.05)
    state = rng.bit_generator.state
    assert draw_lighting(REALISM_PRESETS["clean"], rng).is_identity
    assert rng.bit_generator.state == state  # the clean preset draws nothing


# ------------------------------------------------------------------ wheel slip


def test_wheel_slip_happens_at_the_stated_rate_with_the_stated_size():
    rng = np.random.default_rng(3)
    d = np.full(200_000, 0.15)
    right, _ = slip_wheels(rng, d, d, 0.02, 0.25)
    slipped = right != d
    n = d.size
    assert abs(slipped.mean() - 0.02) < 4 * math.sqrt(0.02 * 0.98 / n)
    assert np.std(right[slipped] / d[slipped] - 1) == pytest.approx(0.25, rel=0.05)


def test_wheel_slip_makes_the_odometric_error_heavy_tailed():
    """Per-step error of the measured step length: Gaussian under eq. 2.2 (excess kurtosis
    about 0), heavy-tailed with slip; errors beyond 5 σ of eq. 2.2 appear in about
    p · P(|N(0, (σ_s δ)²/2)| > 5 σ) of the steps."""
    poses = np.column_stack([np.arange(0, 3000, 0.15), np.zeros(20_000), np.zeros(20_000)])
    truth = 0.15
    errors = {}
    for name, odometry in (("base", Odometry()),
                           ("slip", realism_odometry(RealismConfig(slip_probability=0.05,
                                                                   slip_sigma=0.25)))):
        odo = odometry_readings(poses, odometry, np.random.default_rng(4))
        errors[name] = np.hypot(*np.diff(odo[:, :2], axis=0).T) - truth
    sigma = math.sqrt(0.5 * 2e-5 * truth)  # the mean of two wheels' errors, eq. 2.2
    for name, e in errors.items():
        kurt = np.mean((e - e.mean()) ** 4) / np.var(e) ** 2 - 3
        if name == "base":
            assert abs(kurt) < 0.2 and np.std(e) == pytest.approx(sigma, rel=0.05)
        else:
            assert kurt > 5
    from scipy.stats import norm
    expected = 0.05 * 2 * norm.sf(5 * sigma / (0.25 * truth / math.sqrt(2)))
    tail = np.mean(np.abs(errors["slip"]) > 5 * sigma)
    assert tail == pytest.approx(expected, abs=4 * math.sqrt(expected / poses.shape[0]))
    assert realism_odometry(REALISM_PRESETS["clean"]) == Odometry()


# ------------------------------------------------------------------ configuration


def test_realism_presets_and_tables_load_from_toml(tmp_path):
    path = tmp_path / "c.toml"
    path.write_text('realism_preset = "clean"\n[realism]\npeople_density = 3.0\n')
    config = load_config(path)
    assert config.realism == replace(RealismConfig.clean(), people_density=3.0)
    assert load_config(tmp_path / "c.toml").realism.has_people
    path.write_text('realism_preset = "clean"\n')
    assert load_config(path).realism.is_clean
    default = MissionConfig()
    assert config_from_dict({}).realism == default.realism == RealismConfig.realistic()
    again = tmp_path / "again.toml"
    again.write_text(config_to_toml(config))
    assert load_config(again) == config


@pytest.mark.parametrize(("raw", "field"), [
    ({"realism": {"people_density": -1.0}}, "realism.people_density"),
    ({"realism": {"slip_probability": 1.5}}, "realism.slip_probability"),
    ({"realism": {"camera_layers": 0}}, "realism.camera_layers"),
    ({"realism": {"person_diameter_m": 0.0}}, "realism.person_diameter_m"),
    ({"realism": {"hue_sigma_deg": "big"}}, "realism.hue_sigma_deg"),
    ({"realism": {"crowds": 1}}, "realism.crowds"),
    ({"realism_preset": "dusty"}, "realism_preset"),
])
def test_bad_realism_settings_name_the_field(raw, field):
    with pytest.raises(ConfigError, match=field.replace(".", r"\.")):
        config_from_dict(raw)


def test_effects_scale_and_bad_factors_are_refused():
    base = RealismConfig()
    double = base.scaled(people=2.0, lighting=0.5)
    assert double.people_density == 2 * base.people_density
    assert double.hue_sigma_deg == 0.5 * base.hue_sigma_deg
    assert double.clutter_room_density == base.clutter_room_density
    assert base.scaled(0, 0, 0, 0).is_clean
    with pytest.raises(DomainError, match="slip"):
        base.scaled(slip=-1.0)
    with pytest.raises(DomainError, match=r"realism\.slip_sigma"):
        RealismConfig(slip_sigma=-0.1)
