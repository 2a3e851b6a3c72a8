"""Tables 4.4 / 4.7 of the thesis: recognising rooms by their fingerprints, four ways.

Protocol (thesis §4.3.2.3 and §4.3.3.2, on the simulator's office world instead of the EPFL
building): the robot takes fingerprints of places (laser corners, vertical edges and colour
patches from its panoramic camera, uncertainty of every feature by eq. 3.6–3.7) at 11
random places in each of 7 offices, within 1 m of the room's centre (where the
centre-of-free-space behaviour brings it, §5.4), with roughly the same heading
(σ = 10°).  The first fingerprint of each room is its reference in the database; the next
three join it as the training set of the Bayesian Programs; the remaining 7 per room (49)
are the test set of every method.  The thesis ran one such draw (70 tests); one draw of 49
tests moves a rate by 2 % per test, so we pool five independent draws (245 tests).  A
test is right when the true room comes first; the rank is 1 + the number of rooms scoring
better.  Methods:

* ``global_alignment`` — the smallest global alignment cost (Fig. 4.9 costs: gap 0.6,
  mismatch 1, best over all rotations) against each room's reference;
* ``global_alignment_uncertainty`` — the same with the uncertainty-weighted cost model
  (:meth:`fingerprint_slam.CostModel.with_uncertainty`);
* ``bp_ve_c`` — the Fig. 4.4 program with vertical edges and corners, k = 5 angle-mixture
  components learned from the four training fingerprints of each room;
* ``bp_ve_c_fp`` — the Fig. 4.14 program: the same terms times P(Fp | loc) = 1 / (GA + 1)
  with the plain global alignment against the reference.
"""

from __future__ import annotations

import dataclasses

import numpy as np
from tqdm.auto import tqdm

from fingerprint_slam import CostModel, Fingerprint
from fingerprint_slam.alignment import best_rotation
from fingerprint_slam.experiments.report import ResultTable
from fingerprint_slam.features import extract_features, place_fingerprint
from fingerprint_slam.likelihood import alignment_likelihood, fingerprint_encoder
from fingerprint_slam.sim.camera import CameraConfig, render_panorama
from fingerprint_slam.sim.geometry import compile_world
from fingerprint_slam.sim.lidar import LaserConfig, simulate_scan
from fingerprint_slam.sim.sampling import clearance
from fingerprint_slam.sim.world_file import load_world
from programs.fusion import fusion
from programs.localization import localization

__all__ = ["METHODS", "THESIS", "Observation", "observe_rooms", "run", "score"]

#: the thesis's Table 4.7: (right classifications, mean rank)
THESIS = {
    "minimum_energy": (0.5882, 1.85),
    "bp_ve_c": (0.667, 1.67),
    "global_alignment": (0.75, 1.32),
    "bp_ve_c_fp": (0.824, 1.23),
    "global_alignment_uncertainty": (0.8382, 1.23),
}
METHODS = ("global_alignment", "global_alignment_uncertainty", "bp_ve_c", "bp_ve_c_fp")
LABELS = {
    "minimum_energy": "minimum energy",
    "global_alignment": "global alignment",
    "global_alignment_uncertainty": "global alignment with uncertainty",
    "bp_ve_c": "BP(ve & c), k = 5",
    "bp_ve_c_fp": "BP(ve & c & Fp), k = 5",
}


@dataclasses.dataclass(frozen=True)
class Observation:
    """One place seen by the robot: its room, its fingerprint and its raw feature bearings
    (radians, robot frame) per kind, for the Bayesian Programs."""

    room: str
    fingerprint: Fingerprint
    corners: np.ndarray
    edges: np.ndarray


def _places_near_centre(world, geometry, room: str, n: int, radius: float, rng) -> np.ndarray:
    """n poses (x, y metres; heading ≈ 0, σ 10°) within ``radius`` metres of the room's
    centroid and at least 0.4 m from any obstacle."""
    region = next(r for r in world.regions if r.id == room)
    centre = np.mean(np.asarray(region.polygon[:-1], dtype=float), axis=0)
    found = np.empty((0, 2))
    for _ in range(200):
        r = radius * np.sqrt(rng.random(4 * n))
        a = rng.uniform(-np.pi, np.pi, 4 * n)
        pts = centre + np.c_[r * np.cos(a), r * np.sin(a)]
        found = np.concatenate([found, pts[clearance(geometry, pts, height=0.05) >= 0.4]])
        if len(found) >= n:
            break
    else:
        raise ValueError(f"{room}: no free place within {radius} m of its centre")
    return np.c_[found[:n], rng.normal(0.0, np.radians(10.0), n)]


def observe_rooms(
    rooms: list[str],
    per_room: int,
    rng: np.random.Generator,
    world_name: str = "office",
    radius: float = 1.0,
) -> list[Observation]:
    """``per_room`` observations at random places within ``radius`` metres of the centre of
    each room of the world."""
    world = load_world(world_name)
    geometry = compile_world(world)
    laser, camera = LaserConfig(), CameraConfig()
    out = []
    with tqdm(total=len(rooms) * per_room, desc="fingerprints", leave=False) as bar:
        for room in rooms:
            poses = _places_near_centre(world, geometry, room, per_room, radius, rng)
            for pose in poses:
                scan = simulate_scan(geometry, pose, laser, rng)
                image = render_panorama(geometry, pose, camera, rng)
                features = extract_features(scan, image)
                out.append(Observation(
                    room=room,
                    fingerprint=place_fingerprint(scan, image),
                    corners=np.array([f.angle for f in features if f.symbol == "c"]),
                    edges=np.array([f.angle for f in features if f.symbol == "v"]),
                ))
                bar.update()
    return out


def score(scores: np.ndarray, truth: np.ndarray) -> tuple[float, float]:
    """Right-classification rate and mean rank of the true column; higher score is better."""
    true_score = scores[np.arange(len(truth)), truth]
    ranks = 1 + np.sum(scores > true_score[:, None], axis=1)
    return float(np.mean(ranks == 1)), float(np.mean(ranks))


def _alignment_scores(tests, references, cost) -> np.ndarray:
    return -np.stack([best_rotation(t.fingerprint, references, cost)[0] for t in tests])


def _trial(rooms, per_room, n_train, rng) -> tuple[dict[str, np.ndarray], np.ndarray]:
    """Scores (tests × rooms, higher is better) of every method on one draw of places."""
    observations = observe_rooms(rooms, per_room, rng)
    by_room = {r: [o for o in observations if o.room == r] for r in rooms}
    train = [o for r in rooms for o in by_room[r][:n_train]]
    tests = [o for r in rooms for o in by_room[r][n_train:]]
    truth = np.array([rooms.index(o.room) for o in tests])
    references = [by_room[r][0].fingerprint for r in rooms]

    plain = CostModel.plain()
    scores = {
        "global_alignment": _alignment_scores(tests, references, plain),
        "global_alignment_uncertainty": _alignment_scores(
            tests, references, CostModel.with_uncertainty()
        ),
    }
    data = {"Loc": [o.room for o in train], "C": [o.corners for o in train],
            "VE": [o.edges for o in train]}
    known = {"C": [o.corners for o in tests], "VE": [o.edges for o in tests]}
    bp = localization(rooms, features=("C", "VE"), k=5).identify(data)
    scores["bp_ve_c"] = np.log(bp.ask("Loc", known=["C", "VE"]).batch(known).probs)
    size = max(len(o.fingerprint) for o in observations)
    fused = fusion(rooms, alignment_likelihood(references, plain),
                   fingerprint_encoder(plain, size=size), features=("C", "VE"), k=5)
    question = fused.identify(data).ask("Loc", known=["C", "VE", "Fp"])
    scores["bp_ve_c_fp"] = np.log(
        question.batch({**known, "Fp": [o.fingerprint for o in tests]}).probs
    )
    return scores, truth


def run(seed: int = 0, quick: bool = False, trials: int | None = None) -> ResultTable:
    """Reproduce Table 4.7 over ``trials`` independent draws of places, tests pooled
    (``quick``: 3 rooms, 6 places each, one trial)."""
    rng = np.random.default_rng(seed)
    rooms = [f"office-{i}" for i in range(1, 4 if quick else 8)]
    per_room, n_train = (6, 3) if quick else (11, 4)
    trials = trials or (1 if quick else 5)
    runs = [_trial(rooms, per_room, n_train, rng) for _ in range(trials)]
    scores = {name: np.concatenate([r[0][name] for r in runs]) for name in runs[0][0]}
    truth = np.concatenate([r[1] for r in runs])
    tests = len(truth)

    methods = {}
    rows = []
    for name in ("minimum_energy", "bp_ve_c", "global_alignment", "bp_ve_c_fp",
                 "global_alignment_uncertainty"):
        thesis_right, thesis_rank = THESIS[name]
        if name in scores:
            right, mean_rank = score(scores[name], truth)
            methods[name] = {"right": right, "mean_rank": mean_rank}
            rows.append((LABELS[name], f"{100 * right:.1f}%", f"{mean_rank:.2f}",
                         f"{100 * thesis_right:.2f}%", f"{thesis_rank:.2f}"))
        else:
            rows.append((LABELS[name], "not implemented", "–", f"{100 * thesis_right:.2f}%",
                         f"{thesis_rank:.2f}"))
    return ResultTable(
        name="table4.7",
        title="Table 4.7 — fingerprint matching compared (simulated office world)",
        header=("method", "right classifications", "mean rank", "thesis right", "thesis rank"),
        rows=tuple(rows),
        protocol=(
            f"{len(rooms)} offices of the built-in office world, {per_room} random places per "
            f"room within 1 m of its centre (heading σ 10°); 1 reference and {n_train} "
            f"training fingerprints per room; {trials} independent draw(s) of places, "
            f"{tests} test fingerprints in all; default laser (0.5°, 8 m, σ 5 mm) and camera "
            f"(720 × 60, pixel noise 0.02); seed {seed}."
        ),
        headline={"methods": methods, "tests": tests, "rooms": rooms, "trials": trials,
                  "thesis": {k: {"right": v[0], "mean_rank": v[1]} for k, v in THESIS.items()}},
        notes="The thesis's minimum-energy matcher is not implemented.",
    )
