"""Every bad input gets a typed exception whose message names the culprit."""

from __future__ import annotations

import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import bayesprog as bp

A = bp.Discrete("A", ["a0", "a1"])
B = bp.Discrete("B", ["b0", "b1", "b2"])
Y = bp.Real("Y")


def _ab_program(**table_kw) -> bp.Program:
    return bp.Program(
        [A, B], [bp.P(A, form=bp.Table([0.4, 0.6])), bp.P(B, given=A, form=bp.Table(**table_kw))]
    )


# -- specification ------------------------------------------------------------------------


def test_variable_on_the_left_of_two_terms() -> None:
    with pytest.raises(bp.SpecError, match=r"variable A is on the left of two terms: P\(A\) "
                                           r"and P\(A \| B\)"):
        bp.Program([A, B], [bp.P(A, form=bp.Uniform()), bp.P(B, form=bp.Uniform()),
                            bp.P(A, given=B, form=bp.Uniform())])


def test_right_hand_variable_never_defined() -> None:
    with pytest.raises(bp.SpecError, match=r"P\(A \| Z\): right-hand variable Z is never defined"):
        bp.Program([A], [bp.P(A, given="Z", form=bp.Uniform())])


def test_right_hand_variable_declared_but_on_no_left() -> None:
    with pytest.raises(bp.SpecError, match=r"P\(A \| B\): right-hand variable B is never defined"):
        bp.Program([A, B], [bp.P(A, given=B, form=bp.Uniform())])


def test_cycle_is_named() -> None:
    with pytest.raises(bp.SpecError, match="cycle") as info:
        bp.Program([A, B], [bp.P(A, given=B, form=bp.Uniform()),
                            bp.P(B, given=A, form=bp.Uniform())])
    assert "A" in str(info.value) and "B" in str(info.value)


def test_declared_variable_without_term() -> None:
    with pytest.raises(bp.SpecError, match="variable B is on the left of no term"):
        bp.Program([A, B], [bp.P(A, form=bp.Uniform())])


def test_duplicate_variable_names() -> None:
    with pytest.raises(bp.SpecError, match="variable name A is declared twice"):
        bp.Program([A, bp.Discrete("A", ["x"])], [bp.P(A, form=bp.Uniform())])


def test_term_variable_differing_from_declaration() -> None:
    other = bp.Discrete("A", ["x", "y", "z"])
    with pytest.raises(bp.SpecError, match=r"term P\(A\): variable A differs"):
        bp.Program([A], [bp.P(other, form=bp.Uniform())])


@pytest.mark.parametrize(
    ("values", "message"),
    [([], "needs at least one value"), (["x", "x"], "repeated values 'x'"), ("ab", "sequence")],
)
def test_bad_discrete_values(values, message) -> None:
    with pytest.raises(bp.SpecError, match=message):
        bp.Discrete("D", values)


def test_bad_grid() -> None:
    with pytest.raises(bp.SpecError, match="Real G: grid must be strictly increasing"):
        bp.Real("G", grid=[0.0, 2.0, 1.0])


# -- forms --------------------------------------------------------------------------------


def test_table_of_the_wrong_shape() -> None:
    with pytest.raises(bp.FormError, match=r"term P\(B \| A\): Table probs have shape \(2, 3\), "
                                           r"expected \(3, 2\) \(axes B:3, A:2\)"):
        _ab_program(probs=np.full((2, 3), 0.5))


def test_table_not_summing_to_one_names_the_configuration() -> None:
    probs = np.array([[0.2, 0.5], [0.3, 0.2], [0.5, 0.2]])
    with pytest.raises(bp.FormError, match=r"P\(B \| A\).*sum to 0\.9.*A='a1'"):
        _ab_program(probs=probs)


def test_table_on_a_real_variable() -> None:
    with pytest.raises(bp.FormError, match=r"P\(Y \| A\): Table needs Discrete variables, but Y"):
        bp.Program([A, Y], [bp.P(A, form=bp.Uniform()), bp.P(Y, given=A, form=bp.Table())])


def test_gaussian_on_a_discrete_left() -> None:
    with pytest.raises(bp.FormError, match=r"P\(B \| A\): Gaussian needs a Real left variable, "
                                           r"but B is Discrete"):
        bp.Program([A, B], [bp.P(A, form=bp.Uniform()), bp.P(B, given=A, form=bp.Gaussian())])


def test_gaussian_parameters_of_the_wrong_shape() -> None:
    with pytest.raises(bp.FormError, match=r"P\(Y \| A\): Gaussian mean has shape \(3,\), "
                                           r"expected \(2,\)"):
        bp.Program([A, Y], [bp.P(A, form=bp.Uniform()),
                            bp.P(Y, given=A, form=bp.Gaussian(mean=[0, 1, 2], std=1.0))])


def test_gaussian_indexed_by_a_real_right_hand_variable() -> None:
    z = bp.Real("Z")
    with pytest.raises(bp.FormError, match=r"P\(Y \| Z\).*but Z is Real"):
        bp.Program([z, Y], [bp.P(z, form=bp.Uniform(low=0, high=1)),
                            bp.P(Y, given=z, form=bp.Gaussian())])


def test_angle_mixture_on_a_real_left() -> None:
    with pytest.raises(bp.FormError, match=r"P\(Y \| A\): AngleMixture needs an Angle left"):
        bp.Program([A, Y], [bp.P(A, form=bp.Uniform()),
                            bp.P(Y, given=A, form=bp.AngleMixture(2))])


def test_not_a_form() -> None:
    with pytest.raises(bp.FormError, match=r"term P\(A\): 'uniform' is not a parametric form"):
        bp.Program([A], [bp.P(A, form="uniform")])


def test_uniform_real_without_bounds() -> None:
    with pytest.raises(bp.FormError, match=r"P\(Y\): Uniform on Real Y needs low and high"):
        bp.Program([Y], [bp.P(Y, form=bp.Uniform())])


def test_unidentified_program_cannot_be_asked() -> None:
    with pytest.raises(bp.FormError, match=r"term P\(B \| A\) has free parameters: call "
                                           r"identify"):
        _ab_program().ask(B, A)


# -- questions ----------------------------------------------------------------------------


def test_question_with_an_unknown_name() -> None:
    with pytest.raises(bp.QuestionError, match="'C' is not a variable of the program"):
        _ab_program(probs=np.full((3, 2), 1 / 3)).ask("C", "A")


def test_name_both_searched_and_known() -> None:
    with pytest.raises(bp.QuestionError, match="variable A is both Searched and Known"):
        _ab_program(probs=np.full((3, 2), 1 / 3)).ask(["A", "B"], "A")


def test_searched_or_known_that_is_not_a_variable_is_refused_by_role() -> None:
    program = _ab_program(probs=np.full((3, 2), 1 / 3))
    with pytest.raises(bp.QuestionError, match=r"searched must be a variable.*got int 3"):
        program.ask(searched=3)
    with pytest.raises(bp.QuestionError, match=r"known must be a variable.*got float 1.5"):
        program.ask("B", known=1.5)
    with pytest.raises(bp.QuestionError, match=r"3 is not a variable of the program \(variables"):
        program.ask([3])


def test_call_with_a_name_that_is_not_known_or_missing() -> None:
    q = _ab_program(probs=np.full((3, 2), 1 / 3)).ask("B", "A")
    with pytest.raises(bp.QuestionError, match="'Z' is not a Known variable"):
        q({"A": "a0", "Z": 1})
    with pytest.raises(bp.QuestionError, match="the Known value of A is missing"):
        q({})


def test_searched_real_without_grid() -> None:
    program = bp.Program([A, Y], [bp.P(A, form=bp.Uniform()),
                                  bp.P(Y, given=A, form=bp.Gaussian(mean=[0, 1], std=1.0))])
    with pytest.raises(bp.QuestionError, match="Searched variable Y has no finite axis"):
        program.ask(Y, A)


def test_unknown_real_with_children_needs_a_grid() -> None:
    w = bp.Discrete("W", ["lo", "hi"])
    program = bp.Program(
        [Y, w],
        [bp.P(Y, form=bp.Uniform(low=0.0, high=1.0)),
         bp.P(w, given=Y, form=bp.Functional(lambda w, y: jnp.where(w == 1, jnp.log(y),
                                                                      jnp.log1p(-y))))],
    )
    with pytest.raises(bp.QuestionError, match=r"Unknown variable Y must be summed over for "
                                               r"P\(W \| Y\): give it a grid"):
        program.ask(w)


def test_observation_cannot_be_searched() -> None:
    o = bp.Observation("O")
    program = bp.Program([A, o], [bp.P(A, form=bp.Uniform()),
                                  bp.P(o, given=A, form=bp.Functional(lambda o, a: 0.0 * a))])
    with pytest.raises(bp.QuestionError, match=r"variable O .* can only be Known"):
        program.ask(o)


def test_sampling_needs_an_explicit_key() -> None:
    q = _ab_program(probs=np.full((3, 2), 1 / 3)).ask("A", "B", method="likelihood_weighting",
                                                       samples=100)
    with pytest.raises(bp.QuestionError, match="needs an explicit PRNG key"):
        q({"B": "b1"})


def test_unknown_method() -> None:
    with pytest.raises(bp.QuestionError, match="unknown method 'mcmc'"):
        _ab_program(probs=np.full((3, 2), 1 / 3)).ask("A", method="mcmc")


# -- Known values -------------------------------------------------------------------------


def test_known_value_outside_its_domain() -> None:
    q = _ab_program(probs=np.full((3, 2), 1 / 3)).ask("A", "B")
    with pytest.raises(bp.DomainError, match=r"'b9' is not a value of Discrete B \(values: 'b0'"):
        q({"B": "b9"})
    with pytest.raises(bp.DomainError, match="'b9' is not a value of Discrete B"):
        q.batch({"B": ["b0", "b9"]})


def _gaussian_program() -> bp.Program:
    return bp.Program([A, Y], [bp.P(A, form=bp.Uniform()),
                               bp.P(Y, given=A, form=bp.Gaussian(mean=[0.0, 1.0], std=1.0))])


@pytest.mark.parametrize(
    ("value", "message"),
    [([1.0, 2.0], r"Y: expected a scalar, got shape \(2,\)"), (math.nan, "Y: value nan is not "
     "finite"), ("high", "Y: 'high' is not a number")],
)
def test_known_real_of_the_wrong_shape_or_not_finite(value, message) -> None:
    with pytest.raises(bp.DomainError, match=message):
        _gaussian_program().ask(A, Y)({"Y": value})


def test_known_set_of_the_wrong_shape() -> None:
    ang = bp.Angle("F")
    program = bp.Program(
        [A, ang],
        [bp.P(A, form=bp.Uniform()),
         bp.P(ang, given=A, form=bp.SetOf(bp.AngleMixture(1, weights=[[1.0], [1.0]],
                                                          means=[[0.0], [2.0]],
                                                          sigmas=[[0.3], [0.3]])))],
    )
    q = program.ask(A, ang)
    with pytest.raises(bp.DomainError, match="F: a SetOf value must be a 1-D sequence"):
        q({"F": [[0.1, 0.2]]})
    with pytest.raises(bp.DomainError, match=r"F \(row 1\): element F: row 0 is nan"):
        q.batch({"F": [[0.1], [math.nan]]})


# -- identification data ------------------------------------------------------------------


@pytest.mark.parametrize("bad", [math.nan, math.inf])
def test_nan_or_inf_in_identification_data(bad) -> None:
    program = bp.Program([A, Y], [bp.P(A, form=bp.Table()), bp.P(Y, given=A, form=bp.Gaussian())])
    with pytest.raises(bp.DataError, match=f"data column 'Y': Y: row 2 is {bad}, not finite"):
        program.identify({"A": ["a0", "a1", "a0"], "Y": [0.1, 0.2, bad]})


def test_unknown_label_in_identification_data() -> None:
    with pytest.raises(bp.DataError, match="data column 'B': 'b7' is not a value of Discrete B"):
        _ab_program().identify({"A": ["a0"], "B": ["b7"]})


def test_identification_data_problems() -> None:
    program = _ab_program()
    with pytest.raises(bp.DataError, match="data columns have different lengths"):
        program.identify({"A": ["a0", "a1"], "B": ["b0"]})
    with pytest.raises(bp.DataError, match=r"term P\(B \| A\) is learned from data, but the data "
                                           r"have no column 'A'"):
        program.identify({"B": ["b0"]})
    with pytest.raises(bp.DataError, match="data column 'Q' is not a variable"):
        program.identify({"A": ["a0"], "B": ["b0"], "Q": [1]})


def test_conditioning_value_without_data_is_refused_without_a_prior() -> None:
    with pytest.raises(bp.DataError, match=r"P\(B \| A\): no data for A='a1' and alpha=0; give "
                                           r"alpha > 0 to fall back to the uniform"):
        _ab_program(alpha=0.0).identify({"A": ["a0", "a0"], "B": ["b0", "b2"]})


def test_conditioning_value_without_data_falls_back_to_uniform_with_a_prior() -> None:
    learned = _ab_program(alpha=1.0).identify({"A": ["a0", "a0"], "B": ["b0", "b2"]})
    d = learned.ask("B", "A")({"A": "a1"})
    np.testing.assert_allclose(d.probs, np.full(3, 1 / 3), rtol=1e-12)


def test_gaussian_conditioning_value_without_data_is_refused() -> None:
    program = bp.Program([A, Y], [bp.P(A, form=bp.Table()), bp.P(Y, given=A, form=bp.Gaussian())])
    with pytest.raises(bp.DataError, match=r"P\(Y \| A\): no data for Y when A='a1'"):
        program.identify({"A": ["a0", "a0"], "Y": [0.1, 0.3]})
    with pytest.raises(bp.DataError, match=r"Y has zero spread when A='a0'.*min_std"):
        program.identify({"A": ["a0", "a1", "a1"], "Y": [0.1, 0.3, 0.5]})


def test_angle_mixture_conditioning_value_without_data_is_refused() -> None:
    ang = bp.Angle("F")
    program = bp.Program([A, ang], [bp.P(A, form=bp.Uniform()),
                                    bp.P(ang, given=A, form=bp.SetOf(bp.AngleMixture(2)))])
    with pytest.raises(bp.DataError, match=r"P\(F \| A\): no angles of F when A='a1'"):
        program.identify({"A": ["a0", "a1"], "F": [[0.1, 0.5, 1.0], []]})


def test_angle_mixture_with_fewer_angles_than_components_names_the_term_and_case() -> None:
    ang = bp.Angle("F")
    program = bp.Program([A, ang], [bp.P(A, form=bp.Uniform()),
                                    bp.P(ang, given=A, form=bp.AngleMixture(5))])
    angles = [*np.linspace(-3.0, 3.0, 10), 0.1, 0.2, 0.3]
    with pytest.raises(bp.DataError, match=r"P\(F \| A\): 3 angles of F when A='a1', fewer "
                                           r"than the k=5 components"):
        program.identify({"A": ["a0"] * 10 + ["a1"] * 3, "F": angles})


# -- Known values that are not numbers ------------------------------------------------------


@pytest.mark.parametrize(
    ("value", "why"),
    [(True, "a bool"), (np.bool_(False), "a bool"), ("1.5", "a string"),
     (np.str_("1.5"), "a string"), (None, "is not a number")],
)
def test_known_real_must_be_a_number(value, why) -> None:
    with pytest.raises(bp.DomainError, match=rf"Y: .* is not a number.*{why}|Y: .*{why}"):
        _gaussian_program().ask(A, Y)({"Y": value})


def test_an_uncertainty_given_as_a_string_is_refused_by_name() -> None:
    u = bp.Real("Uncertainty")
    program = bp.Program([A, u], [bp.P(A, form=bp.Uniform()),
                                  bp.P(u, given=A, form=bp.Gaussian(mean=[0.5, 0.9], std=0.1))])
    with pytest.raises(bp.DomainError, match=r"Uncertainty: '0\.5' is not a number"):
        program.ask(A, u)({"Uncertainty": "0.5"})
    with pytest.raises(bp.DomainError, match=r"Uncertainty: row 1: '0\.5' is not a number"):
        program.ask(A, u).batch({"Uncertainty": [0.5, "0.5"]})
    with pytest.raises(bp.DomainError, match=r"Uncertainty: the column is not numeric \(bool\)"):
        program.ask(A, u).batch({"Uncertainty": np.array([True, False])})


def test_many_values_where_one_is_expected_point_to_batch() -> None:
    with pytest.raises(bp.DomainError, match=r"Y: .*; use `\.batch\(\.\.\.\)` for many "
                                             r"rows"):
        _gaussian_program().ask(A, Y)({"Y": np.array([0.1, 0.2])})
    q = _ab_program(probs=np.full((3, 2), 1 / 3)).ask("A", "B")
    with pytest.raises(bp.DomainError, match=r"B: expected one value, got a list of 2; use "
                                             r"`\.batch\(\.\.\.\)` for many rows"):
        q({"B": ["b0", "b1"]})
    assert q.batch({"B": ["b0", "b1"]}).probs.shape == (2, 2)


# -- evidence of probability zero ---------------------------------------------------------


def _deterministic_or() -> bp.Program:
    """E = A or C, as asia's 'either': a deterministic table."""
    c = bp.Discrete("C", ["c0", "c1"])
    e = bp.Discrete("E", ["no", "yes"])
    table = np.zeros((2, 2, 2))
    for i in range(2):
        for j in range(2):
            table[int(i or j), i, j] = 1.0
    return bp.Program(
        [A, c, e],
        [bp.P(A, form=bp.Table([0.5, 0.5])), bp.P(c, form=bp.Table([0.7, 0.3])),
         bp.P(e, given=[A, c], form=bp.Table(table))],
    )


def test_zero_evidence_names_the_term() -> None:
    q = _deterministic_or().ask("C", ["A", "E"])
    with pytest.raises(bp.ZeroEvidenceError, match=r"P\(E \| A C\) gives probability zero") as e:
        q({"A": "a1", "E": "no"})
    assert e.value.terms == ("P(E | A C)",)
    assert q({"A": "a1", "E": "yes"}).probs == pytest.approx([0.7, 0.3])


def test_zero_evidence_in_a_batch_names_the_rows() -> None:
    q = _deterministic_or().ask("C", ["A", "E"])
    with pytest.raises(bp.ZeroEvidenceError,
                       match=r"in rows 1, 2 has probability zero; P\(E \| A C\)"):
        q.batch({"A": ["a0", "a1", "a1"], "E": ["yes", "no", "no"]})


def test_zero_evidence_from_a_combination_of_terms() -> None:
    # Y1 = X and Y2 = X deterministically; Y1 = 0, Y2 = 1 is impossible though each term
    # alone allows it for some X.
    x = bp.Discrete("X", [0, 1])
    y1 = bp.Discrete("Y1", [0, 1])
    y2 = bp.Discrete("Y2", [0, 1])
    same = np.eye(2)
    program = bp.Program([x, y1, y2], [bp.P(x, form=bp.Uniform()),
                                       bp.P(y1, given=x, form=bp.Table(same)),
                                       bp.P(y2, given=x, form=bp.Table(same))])
    with pytest.raises(bp.ZeroEvidenceError, match="together give probability zero") as e:
        program.ask(x, [y1, y2])({"Y1": 0, "Y2": 1})
    assert set(e.value.terms) == {"P(Y1 | X)", "P(Y2 | X)"}


def test_zero_evidence_from_a_continuous_term() -> None:
    program = bp.Program([A, Y], [bp.P(A, form=bp.Uniform()),
                                  bp.P(Y, given=A, form=bp.Uniform(low=0.0, high=1.0))])
    with pytest.raises(bp.ZeroEvidenceError, match=r"P\(Y \| A\) gives probability zero"):
        program.ask(A, Y)({"Y": 2.0})


def test_zero_evidence_under_likelihood_weighting() -> None:
    q = _deterministic_or().ask("C", ["A", "E"], method="likelihood_weighting", samples=64)
    with pytest.raises(bp.ZeroEvidenceError, match=r"P\(E \| A C\) gives probability zero"):
        q({"A": "a1", "E": "no"}, key=jax.random.key(0))


def test_nan_from_a_functional_is_reported_not_returned() -> None:
    o = bp.Observation("O")
    log_gap = bp.Functional(lambda o, a: jnp.log(o - a))
    program = bp.Program([A, o], [bp.P(A, form=bp.Uniform()), bp.P(o, given=A, form=log_gap)])
    q = program.ask(A, o)
    with pytest.raises(bp.FormError, match=r"the answer is NaN; NaN comes from P\(O \| A\)"):
        q({"O": -1.0})


# -- one hierarchy for the whole project (issue 15) ---------------------------------------


def _project_exception_classes() -> list[type]:
    """Every exception class defined in bayesprog, programs and fingerprint_slam."""
    import importlib
    import inspect
    import pkgutil

    found = []
    for package_name in ("bayesprog", "programs", "fingerprint_slam"):
        package = importlib.import_module(package_name)
        modules = [package] + [
            importlib.import_module(info.name)
            for info in pkgutil.walk_packages(package.__path__, prefix=f"{package_name}.")
            if not info.name.endswith(".__main__")  # a command line, run on import
        ]
        for module in modules:
            for _, cls in inspect.getmembers(module, inspect.isclass):
                if issubclass(cls, BaseException) and cls.__module__ == module.__name__:
                    found.append(cls)
    return found


def test_every_project_exception_derives_from_bayesprog_error() -> None:
    classes = _project_exception_classes()
    names = {c.__name__ for c in classes}
    assert {"PomdpFormatError", "CarmenFormatError", "WorldFormatError", "MapFileError"} <= names
    outside = [f"{c.__module__}.{c.__qualname__}" for c in classes
               if not issubclass(c, bp.BayesProgError)]
    assert outside == []


def test_file_format_errors_are_data_errors_and_value_errors() -> None:
    from bayesprog.errors import FileFormatError
    from fingerprint_slam.io.carmen import CarmenFormatError
    from fingerprint_slam.io.mapfile import MapFileError
    from fingerprint_slam.sim.world import WorldFormatError

    for cls in (bp.PomdpFormatError, CarmenFormatError, WorldFormatError, MapFileError):
        assert issubclass(cls, FileFormatError)
        assert issubclass(cls, bp.DataError) and issubclass(cls, ValueError)
    error = CarmenFormatError("log.gz", 12, "FLASER: bad")
    assert (str(error), error.path, error.source, error.line) == (
        "log.gz:12: FLASER: bad", "log.gz", "log.gz", 12)
    import pickle

    again = pickle.loads(pickle.dumps(error))
    assert type(again) is CarmenFormatError and str(again) == str(error) and again.line == 12
    again = pickle.loads(pickle.dumps(FileFormatError("f: x", source="f", line=3, field="a")))
    assert (str(again), again.source, again.line, again.field) == ("f: x", "f", 3, "a")


def test_short_repr_never_fails() -> None:
    from bayesprog.errors import short_repr

    assert short_repr(10**5000) == "<integer of about 5001 digits>"
    assert short_repr(-(10**400)).startswith("-<integer of about 40")
    assert short_repr("x" * 1000).endswith("xxxxxxx'") and len(short_repr("x" * 1000)) < 70

    class Broken:
        def __repr__(self):
            raise RuntimeError("no")

    assert short_repr(Broken()) == "<Broken>"
    assert short_repr([10**5000]) == "<list>"


def test_zero_evidence_d_separated_from_the_searched_variable() -> None:
    # P(X) P(W) P(Y | W): Y = 1 needs W = 1, which has probability zero.  X does not depend
    # on Y, so the answer needs neither term of W, yet P(X | Y = 1) is undefined.
    x = bp.Discrete("X", [0, 1])
    w = bp.Discrete("W", [0, 1])
    y = bp.Discrete("Y", [0, 1])
    program = bp.Program([x, w, y], [bp.P(x, form=bp.Table([0.3, 0.7])),
                                     bp.P(w, form=bp.Table([1.0, 0.0])),
                                     bp.P(y, given=w, form=bp.Table(np.eye(2)))])
    q = program.ask(x, y)
    assert q({"Y": 0}).probs == pytest.approx([0.3, 0.7])
    with pytest.raises(bp.ZeroEvidenceError, match="together give probability zero") as e:
        q({"Y": 1})
    assert e.value.terms == ("P(Y | W)",)
    with pytest.raises(bp.ZeroEvidenceError, match=r"in rows 1 has probability zero"):
        q.compile().batch({"Y": [0, 1]})


def test_an_evidence_check_too_large_to_build_leaves_the_answer_unchecked(monkeypatch) -> None:
    # The check of the d-separated terms would build 4 entries, over a limit of 3 that the
    # answer (2 entries) stays under: the question is answered, the check skipped.
    import bayesprog.inference.exact as exact

    monkeypatch.setattr(exact, "MAX_STEP_ENTRIES", 3)
    x = bp.Discrete("X", [0, 1])
    w = bp.Discrete("W", [0, 1, 2, 3])
    y = bp.Discrete("Y", [0, 1])
    program = bp.Program([x, w, y], [bp.P(x, form=bp.Table([0.3, 0.7])),
                                     bp.P(w, form=bp.Table([0.25] * 4)),
                                     bp.P(y, given=w, form=bp.Table([[1, 1, 0, 0],
                                                                     [0, 0, 1, 1]]))])
    q = program.ask(x, y)
    assert q._inference.evidence is None
    assert q({"Y": 1}).probs == pytest.approx([0.3, 0.7])


def test_nan_in_a_term_d_separated_from_the_searched_variable_is_reported() -> None:
    # P(X) P(W) P(O | W) with log(O − W): O = −1 gives NaN in a term the answer of X does
    # not need; the evidence check carries it to a FormError naming that term.
    x = bp.Discrete("X", [0, 1])
    w = bp.Discrete("W", [0, 1])
    o = bp.Observation("O")
    log_gap = bp.Functional(lambda o, w: jnp.log(o - w))
    program = bp.Program([x, w, o], [bp.P(x, form=bp.Table([0.3, 0.7])),
                                     bp.P(w, form=bp.Uniform()),
                                     bp.P(o, given=w, form=log_gap)])
    q = program.ask(x, o)
    assert q({"O": 5.0}).probs == pytest.approx([0.3, 0.7])
    with pytest.raises(bp.FormError, match=r"NaN comes from P\(O \| W\)"):
        q({"O": -1.0})
    with pytest.raises(bp.FormError, match=r"NaN comes from P\(O \| W\)"):
        q.compile().batch({"O": [5.0, -1.0]})


def test_the_direct_and_the_planned_evidence_checks_agree(monkeypatch) -> None:
    # the same impossible and possible evidence, checked by the one-einsum path and, with
    # its size limit at zero, by the planned contraction
    import bayesprog.inference.exact as exact

    x = bp.Discrete("X", [0, 1])
    w = bp.Discrete("W", [0, 1, 2])
    y = bp.Discrete("Y", [0, 1])
    for limit in (exact.DIRECT_CHECK_ENTRIES, 0):
        monkeypatch.setattr(exact, "DIRECT_CHECK_ENTRIES", limit)
        program = bp.Program([x, w, y], [bp.P(x, form=bp.Table([0.3, 0.7])),
                                         bp.P(w, form=bp.Table([0.5, 0.5, 0.0])),
                                         bp.P(y, given=w, form=bp.Table([[1, 1, 0],
                                                                         [0, 0, 1]]))])
        q = program.ask(x, y)
        assert q({"Y": 0}).probs == pytest.approx([0.3, 0.7])
        with pytest.raises(bp.ZeroEvidenceError):
            q({"Y": 1})
        assert (q._inference._direct is None) == (limit == 0)
