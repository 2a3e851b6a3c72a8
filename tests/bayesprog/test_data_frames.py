"""pandas DataFrames as data sets: ``identify``/``update`` and ``batch`` take them as pgmpy's
``fit`` does, with the same results as a dict of the same columns."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

import bayesprog as bp

LOC = bp.Discrete("Loc", ["a", "b", "c"])
DOOR = bp.Discrete("Door", ["open", "closed"])
Y = bp.Real("Y")


def _program() -> bp.Program:
    return bp.Program(
        [LOC, DOOR, Y],
        [bp.P(LOC, form=bp.Table()), bp.P(DOOR, given=LOC, form=bp.Table(alpha=0.5)),
         bp.P(Y, given=[LOC, DOOR], form=bp.Gaussian())],
    )


def _columns(seed: int, n: int = 200) -> dict:
    rng = np.random.default_rng(seed)
    loc = rng.choice(3, n)
    door = rng.choice(2, n)
    return {"Loc": [LOC.values[i] for i in loc], "Door": [DOOR.values[i] for i in door],
            "Y": rng.normal(loc + 2.0 * door, 0.5)}


def _thetas(program: bp.Program) -> list[np.ndarray]:
    return [np.asarray(a) for p in program.params for a in p["theta"].values()]


@pytest.mark.parametrize("categorical", [False, True])
def test_a_data_frame_and_a_dict_identify_the_same_program(categorical: bool) -> None:
    columns = _columns(0)
    frame = pd.DataFrame(columns)
    if categorical:  # categories in another order than the variables' values
        frame["Loc"] = pd.Categorical(frame["Loc"], categories=["c", "a", "b"])
        frame["Door"] = frame["Door"].astype("category")
    from_dict, from_frame = _program().identify(columns), _program().identify(frame)
    for a, b in zip(_thetas(from_dict), _thetas(from_frame), strict=True):
        np.testing.assert_array_equal(a, b)
    more = _columns(1, 50)
    for a, b in zip(_thetas(from_dict.update(more)),
                    _thetas(from_frame.update(pd.DataFrame(more))), strict=True):
        np.testing.assert_array_equal(a, b)


def test_a_data_frame_and_a_dict_give_the_same_batch_answers() -> None:
    program = _program().identify(_columns(0))
    q = program.ask("Loc", ["Door", "Y"])
    rows = _columns(2, 30)
    by_dict = q.batch({"Door": rows["Door"], "Y": rows["Y"]})
    # The whole data frame, as pgmpy takes it: other variables' columns are ignored.
    by_frame = q.batch(pd.DataFrame(rows))
    np.testing.assert_array_equal(by_dict.probs, by_frame.probs)
    q.compile()
    np.testing.assert_allclose(q.batch(pd.DataFrame(rows)).probs, by_dict.probs, rtol=1e-12)


def test_a_column_that_names_no_variable_is_refused_by_name() -> None:
    frame = pd.DataFrame({**_columns(0, 20), "Colour": ["red"] * 20})
    with pytest.raises(bp.DataError, match="data column 'Colour' is not a variable"):
        _program().identify(frame)
    q = _program().identify(_columns(0)).ask("Loc", "Y")
    with pytest.raises(bp.QuestionError, match="column 'Colour' names no variable"):
        q.batch(frame)
    with pytest.raises(bp.QuestionError, match="no column for the Known variable Y"):
        q.batch(frame.drop(columns=["Y", "Colour"]))
