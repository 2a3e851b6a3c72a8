"""Tables 5.1, 5.2 and 5.3 of the thesis: indoor structures and doors by Bayesian Programming.

Protocol (thesis §5.5.4, on simulated scenes of :mod:`fingerprint_slam.experiments.scenes`
with the default laser: 0.5°, 8 m, σ = 5 mm): the Fig. 5.7 program
P(State O1 … O8) = P(State) Π_i P(O_i | State), a Gaussian per state and sector learned
with eq. 5.23–5.24, is identified on 25 placements per situation, then asked
P(State | O1 … O8) on 50 new placements per situation.  Table 5.1 uses the seven indoor
structures on the 360° view, Table 5.2 the five door types on the zone facing the door.
Table 5.3 re-learns both programs on 50 placements per situation and runs 250 tests, 50
indoor structures and 200 doors, counting exact recognitions, satisfactory substitutions
(a confusion among open, partly open left and partly open right doors) and false ones.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
from tqdm.auto import tqdm

from fingerprint_slam.experiments.report import ResultTable, plot_confusion
from fingerprint_slam.experiments.scenes import door_observation, structure_observation
from fingerprint_slam.vocabulary import DOORS, STRUCTURES
from programs.structure import observation_names, structure

__all__ = ["THESIS", "confusion_matrix", "learn", "run_5_1", "run_5_2", "run_5_3"]

#: the thesis's headline figures
THESIS = {"table5.1": 0.922, "table5.2": 0.804,
          "table5.3": {"recognized": 0.824, "satisfactory": 0.072, "false": 0.104}}
#: Table 5.1's and 5.2's diagonals as printed in the thesis, in the order of STRUCTURES/DOORS
THESIS_DIAGONAL = {
    "table5.1": (0.98, 0.82, 0.96, 0.86, 0.90, 0.98, 0.96),
    "table5.2": (0.90, 0.76, 0.90, 0.60, 0.86),
}
SYMBOLS = {"corridor": "║", "left_L": "╗", "right_L": "╔", "left_T": "╣", "right_T": "╠",
           "middle_T": "╦", "X": "╬", "none": "nd", "closed": "cd", "open": "od",
           "partly_open_left": "lpod", "partly_open_right": "rpod"}
SATISFACTORY = {"open", "partly_open_left", "partly_open_right"}

Observe = Callable[[str, np.random.Generator], np.ndarray]


def _observations(states, observe: Observe, per_state: int, rng, bar) -> tuple[list, np.ndarray]:
    labels, rows = [], []
    for s in states:
        for _ in range(per_state):
            labels.append(s)
            rows.append(observe(s, rng))
            bar.update()
    return labels, np.array(rows)


def learn(states, labels, rows):
    """The Fig. 5.7 program over ``states`` identified on (labels, sector maxima) and its
    question P(State | O1 … On)."""
    names = observation_names(rows.shape[1])
    data = {"State": list(labels), **{n: rows[:, j] for j, n in enumerate(names)}}
    program = structure(states, n=rows.shape[1]).identify(data)
    return program.ask("State", known=names)


def recognise(question, rows: np.ndarray, states) -> list:
    """argmax_State P(State | O1 … On) for each row of sector maxima."""
    names = observation_names(rows.shape[1])
    probs = question.batch({n: rows[:, j] for j, n in enumerate(names)}).probs
    return [states[i] for i in np.argmax(probs, axis=1)]


def confusion_matrix(truth, guess, states) -> np.ndarray:
    """Row-normalised confusion: entry [i, j] is the fraction of situation i recognised as j."""
    index = {s: i for i, s in enumerate(states)}
    m = np.zeros((len(states), len(states)))
    for t, g in zip(truth, guess, strict=True):
        m[index[t], index[g]] += 1
    return m / np.maximum(m.sum(axis=1, keepdims=True), 1)


def _confusion_table(name, title, states, observe, seed, train, test, protocol) -> ResultTable:
    rng = np.random.default_rng(seed)
    with tqdm(total=len(states) * (train + test), desc=name, leave=False) as bar:
        labels, rows = _observations(states, observe, train, rng, bar)
        question = learn(states, labels, rows)
        truth, test_rows = _observations(states, observe, test, rng, bar)
    guess = recognise(question, test_rows, states)
    m = confusion_matrix(truth, guess, states)
    average = float(np.mean(np.diag(m)))
    header = ("observed \\ recognised", *[SYMBOLS[s] for s in states], "thesis diagonal")
    rows_out = tuple(
        (SYMBOLS[s], *[f"{100 * v:.0f}%" if v > 0 else "" for v in m[i]],
         f"{100 * THESIS_DIAGONAL[name][i]:.0f}%")
        for i, s in enumerate(states)
    )
    rows_out += (("average", *[""] * len(states), f"ours {100 * average:.1f}% · thesis "
                  f"{100 * THESIS[name]:.1f}%"),)
    return ResultTable(
        name=name,
        title=title,
        header=header,
        rows=rows_out,
        protocol=protocol.format(train=train, test=test, seed=seed),
        headline={"average": average, "confusion": m.tolist(), "states": list(states),
                  "thesis_average": THESIS[name]},
        plot=lambda: plot_confusion(m, [f"{SYMBOLS[s]} {s}" for s in states],
                                    f"{title.split(' — ')[0]}: {100 * average:.1f}% average"),
    )


def run_5_1(seed: int = 0, quick: bool = False) -> ResultTable:
    """Table 5.1: recognition of the seven indoor structures."""
    return _confusion_table(
        "table5.1", "Table 5.1 — indoor structure recognition (simulated placements)",
        STRUCTURES, structure_observation, seed, 10 if quick else 25, 10 if quick else 50,
        "Fig. 5.7 program, State = 7 indoor structures, O_i = maximum laser range in 8 sectors "
        "of 45° (Fig. 5.8a); {train} training and {test} test placements per structure, random "
        "corridor widths, arm lengths, robot offset (±0.3 m) and heading (σ 5°), a person in a "
        "third of the scenes; seed {seed}.",
    )


def run_5_2(seed: int = 0, quick: bool = False) -> ResultTable:
    """Table 5.2: recognition of the five door types."""
    return _confusion_table(
        "table5.2", "Table 5.2 — door detection (simulated placements)",
        DOORS, door_observation, seed, 10 if quick else 25, 10 if quick else 50,
        "Fig. 5.7 program, State = 5 door types, O_i = maximum laser range in 8 slices of the "
        "90° zone facing the door (Fig. 5.8b), door on the robot's left or right; {train} "
        "training and {test} test placements per door type, random corridor and door widths, "
        "robot offset (±0.3 m) and heading (σ 5°), a person in a third of the scenes; seed "
        "{seed}.",
    )


def run_5_3(seed: int = 0, quick: bool = False) -> ResultTable:
    """Table 5.3: both programs together over 250 tests (50 structures, 200 doors)."""
    rng = np.random.default_rng(seed)
    train = 10 if quick else 50
    n_struct, n_door = (10, 40) if quick else (50, 200)
    total = (len(STRUCTURES) + len(DOORS)) * train + n_struct + n_door
    with tqdm(total=total, desc="table5.3", leave=False) as bar:
        q_struct = learn(STRUCTURES, *_observations(STRUCTURES, structure_observation, train,
                                                     rng, bar))
        q_door = learn(DOORS, *_observations(DOORS, door_observation, train, rng, bar))
        truth_s = [STRUCTURES[i] for i in rng.integers(len(STRUCTURES), size=n_struct)]
        truth_d = [DOORS[i] for i in rng.integers(len(DOORS), size=n_door)]
        rows_s = np.array([structure_observation(s, rng) for s in truth_s])
        bar.update(n_struct)
        rows_d = np.array([door_observation(s, rng) for s in truth_d])
        bar.update(n_door)
    guess = recognise(q_struct, rows_s, STRUCTURES) + recognise(q_door, rows_d, DOORS)
    truth = truth_s + truth_d
    right = sum(t == g for t, g in zip(truth, guess, strict=True))
    satisfactory = sum(t != g and t in SATISFACTORY and g in SATISFACTORY
                       for t, g in zip(truth, guess, strict=True))
    false = len(truth) - right - satisfactory
    n = len(truth)
    thesis = THESIS["table5.3"]
    rows = (
        ("Number", n, right, satisfactory, false),
        ("% (ours)", "100%", f"{100 * right / n:.1f}%", f"{100 * satisfactory / n:.1f}%",
         f"{100 * false / n:.1f}%"),
        ("% (thesis)", "100%", f"{100 * thesis['recognized']:.1f}%",
         f"{100 * thesis['satisfactory']:.1f}%", f"{100 * thesis['false']:.1f}%"),
    )
    return ResultTable(
        name="table5.3",
        title="Table 5.3 — global recognition of indoor structures and doors",
        header=("", "Tests", "Recognized", "Satisf. substituted", "False substituted"),
        rows=rows,
        protocol=(
            f"Both Fig. 5.7 programs re-learnt on {train} placements per situation; "
            f"{n_struct} indoor-structure and {n_door} door tests with random situations; a "
            "satisfactory substitution confuses open / partly open left / partly open right "
            f"doors; seed {seed}."
        ),
        headline={"recognized": right / n, "satisfactory": satisfactory / n, "false": false / n,
                  "tests": n, "thesis": thesis},
    )
