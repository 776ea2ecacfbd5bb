"""Rule files: declarations, includes, rule books, and every semantic error with its position."""

import numpy as np
import pytest

from stlkit.errors import RuleBookError, StlError, StlNameError, StlTypeError
from stlkit.lang.compile import compile_formula
from stlkit.lang.program import load_rules
from stlkit.lang.registry import Registry, Trace


def registry() -> Registry:
    reg = Registry()

    @reg.predicate("vehicle", "vehicle")
    def in_front_of(ctx, a, b):
        return b.x - a.x

    @reg.predicate("vehicle")
    def slow(ctx, a):
        return 10.0 - a.v

    @reg.predicate("vehicle", "number", params={"margin": 1.0})
    def faster_than(ctx, a, v):
        return a.v - v - ctx.params["margin"]

    return reg


def write(tmp_path, name, text):
    path = tmp_path / name
    path.write_text(text)
    return path


def error_of(tmp_path, text, cls=StlNameError):
    path = write(tmp_path, "r.stl", text)
    with pytest.raises(cls) as info:
        load_rules(path, registry=registry())
    return info.value


GOOD = '''\
param t_c = 3.0 s
param v_min = 5
def queue(x) := exists>=2 y: in_front_of(x, y) & slow(y)
rule R1 "Do not pass a queue" (StVO §7(2)):
    G(forall x: in_front_of(ego, x) & queue(x) -> faster_than(ego, v_min))
rule R2 "Slow down" (§3): G(speed < 30)
rulebook book: R1 > {R2}
'''


def test_a_good_file_loads_and_compiles(tmp_path):
    rs = load_rules(write(tmp_path, "r.stl", GOOD), registry=registry())
    assert list(rs.rules) == ["R1", "R2"]
    assert rs.rulebook("book").ranks == (("R1",), ("R2",))
    assert rs.param_values() == {"t_c": 3.0, "v_min": 5.0}
    ev = rs.compile("R1", 0.5, registry())
    ego = {"x": np.zeros(2), "v": np.array([5.0, 5.0]), "speed": np.zeros(2)}
    others = {"x": np.array([[5.0, 5.0], [9.0, 9.0], [12.0, 12.0]]), "v": np.array([[3.0, 3.0], [2.0, 20], [1, 1]])}
    rho = ev(Trace(ego, others))
    # faster_than(ego, v_min) = 5 - 5 - 1 = -1. At t=0 the vehicle at 5 m heads a queue (its second
    # best witness, at 9 m, gives min(4, 10 - 2) = 4), so the rule body is max(-min(5, 4), -1) = -1
    # for it. At t=1 the vehicle at 9 m is fast, the queue value of the first drops to 0, and the
    # body is 0 at best; G takes the minimum from t onwards.
    np.testing.assert_allclose(rho, [-1.0, 0.0])


def test_the_normalised_text_reads_back(tmp_path):
    rs = load_rules(write(tmp_path, "r.stl", GOOD), registry=registry())
    again = load_rules(write(tmp_path, "again.stl", rs.unparse()), registry=registry())
    assert again.rules == rs.rules and again.defs == rs.defs and again.rulebooks == rs.rulebooks


def test_includes_resolve_relative_to_the_including_file(tmp_path):
    (tmp_path / "lib").mkdir()
    write(tmp_path / "lib", "defs.stl", 'param v_min = 5\ndef queue(x) := slow(x)\n')
    main = write(tmp_path, "main.stl", 'include "lib/defs.stl"\nrule R "t" (law): G(forall x: queue(x))\n')
    rs = load_rules(main, registry=registry())
    assert set(rs.defs) == {"queue"} and set(rs.rules) == {"R"}


def test_include_cycle_is_refused(tmp_path):
    write(tmp_path, "a.stl", 'include "b.stl"\n')
    write(tmp_path, "b.stl", 'include "a.stl"\n')
    with pytest.raises(StlNameError, match="include cycle: a.stl -> b.stl -> a.stl"):
        load_rules(tmp_path / "a.stl", registry=registry())


def test_missing_include_names_the_file(tmp_path):
    err = error_of(tmp_path, 'include "nope.stl"\n')
    assert err.message == "include 'nope.stl': rule file not found" and err.file.endswith("r.stl")
    assert (err.line, err.column) == (1, 1)  # at the include


@pytest.mark.parametrize("text, message, line, column, cls", [
    ('rule R "t" (l): G(forall x: in_frnt_of(ego, x))', "unknown predicate 'in_frnt_of'; did you mean 'in_front_of'?",
     1, 29, StlNameError),
    ('rule R "t" (l): G(forall x: in_front_of(ego))', "in_front_of takes 2 arguments, got 1", 1, 29, StlTypeError),
    ('rule R "t" (l): G(in_front_of(ego, x))', "variable 'x' is not bound here", 1, 36, StlNameError),
    ('rule R "t" (l): forall x: forall x: slow(x)', "variable 'x' shadows", 1, 34, StlNameError),
    ('rule R "t" (l): forall ego: slow(ego)', "'ego' is the vehicle the rule is about", 1, 24, StlNameError),
    ('rule R "t" (l): G[3, 1] slow(ego)', "interval [3, 1] is empty", 1, 17, StlTypeError),
    ('rule R "t" (l): G[-1, 1] slow(ego)', "must not be negative", 1, 17, StlTypeError),
    ('rule R "t" (l): G[inf, inf] slow(ego)', "cannot start at inf", 1, 17, StlTypeError),
    ('rule R "t" (l): G[0, t_x] slow(ego)', "unknown param 't_x'", 1, 17, StlNameError),
    ('rule R "t" (l): faster_than(ego, ego)', "argument 2 of faster_than must be a number", 1, 34, StlTypeError),
    ('rule R "t" (l): slow(3)', "argument 1 of slow must be a vehicle", 1, 22, StlTypeError),
    ('rule R "t" (l): slow(ego)\nrule R "u" (l): slow(ego)', "'R' is declared twice", 2, 1, StlNameError),
    ('def d(x) := e(x)\ndef e(x) := d(x)\nrule R "t" (l): d(ego)', "def d is recursive: d -> e -> d", 1, 1,
     StlNameError),
    ('rule R "t" (l): slow(ego)\nrulebook b: R > Q', "rule book b names unknown rule 'Q'", 2, 1,
     RuleBookError),
    ('rule R "t" (l): slow(ego)\nrule Q "t" (l): slow(ego)\nrulebook b: R > Q > R', "has a cycle: R appears at rank 1 "
     "and at rank 3", 3, 1, RuleBookError),
    ('rule R "t" (l): slow(ego)\nrulebook b: {R, R}', "appears twice in one rank", 2, 1, RuleBookError),
])
def test_semantic_errors(tmp_path, text, message, line, column, cls):
    err = error_of(tmp_path, text, cls)
    assert message in err.message
    assert (err.line, err.column) == (line, column)
    assert err.file.endswith("r.stl")
    if line is not None:
        src, caret = str(err).splitlines()[-2:]
        assert src == text.splitlines()[line - 1] and caret == " " * (column - 1) + "^"


def test_bound_not_a_multiple_of_dt_is_reported_with_both_numbers(tmp_path):
    rs = load_rules(write(tmp_path, "r.stl", 'param t = 0.3 s\nrule R "t" (l): G[0, t] slow(ego)'),
                    registry=registry())
    with pytest.raises(StlTypeError, match=r"bound 0.3 s is not a whole multiple of dt = 0.04 s \(7.5 samples\)"):
        rs.compile("R", 0.04, registry())
    rs.compile("R", 0.1, registry())  # 3 samples: fine


def test_unknown_rule_and_unknown_param_override(tmp_path):
    rs = load_rules(write(tmp_path, "r.stl", GOOD), registry=registry())
    with pytest.raises(StlNameError, match="unknown rule 'R3'"):
        rs.compile("R3", 0.1, registry())
    with pytest.raises(StlNameError, match="unknown param 'v_mn'; did you mean 'v_min'"):
        rs.param_values({"v_mn": 3})


def test_unknown_signal_suggests_a_close_name():
    with pytest.raises(StlNameError, match="unknown signal 'sped'; did you mean 'speed'"):
        compile_formula("G(sped < 3)", 0.1, signals=["speed", "gap"])


def test_params_override_predicate_defaults():
    reg = registry()
    ego = {"x": np.zeros(1), "v": np.array([10.0])}
    base = compile_formula("faster_than(ego, 2)", 1.0, registry=reg)(Trace(ego))
    more = compile_formula("faster_than(ego, 2)", 1.0, registry=reg, params={"margin": 3.0})(Trace(ego))
    np.testing.assert_allclose([base[0], more[0]], [7.0, 5.0])


def test_several_paths_combine_into_one_rule_set(tmp_path):
    from stlkit.traffic.rulefiles import builtin_rules_dir, load_rules

    mine = write(tmp_path, "mine.stl", 'rule R_SL "Slow" (law): G(speed < 30)\n')
    rs = load_rules([builtin_rules_dir(), mine])
    assert {"R_G1", "R_I2", "R_I6", "R_SL"} <= set(rs.rules)
    clash = write(tmp_path, "clash.stl", 'rule R_G1 "Again" (law): G(speed < 30)\n')
    with pytest.raises(StlNameError, match="'R_G1' is declared twice"):
        load_rules([builtin_rules_dir(), clash])


@pytest.mark.parametrize("files, where, message", [
    ({"main.stl": 'include "missing.stl"\n'}, "main.stl:1:1", "include 'missing.stl': rule file not found"),
    ({"main.stl": 'param p = 1\ninclude "b.stl"\n', "b.stl": 'include "main.stl"\n'}, "b.stl:1:1",
     "include 'main.stl': include cycle: main.stl -> b.stl -> main.stl"),
    ({"main.stl": 'rule A "a" (x):\n    G(speed > 0)\n\nrulebook book: A > Bee\n'}, "main.stl:4:1",
     "rule book book names unknown rule 'Bee'"),
])
def test_include_and_rule_book_errors_point_at_their_line(tmp_path, monkeypatch, files, where, message):
    monkeypatch.chdir(tmp_path)
    for name, text in files.items():
        (tmp_path / name).write_text(text)
    with pytest.raises(StlError) as info:
        load_rules("main.stl", registry=registry())
    assert str(info.value).startswith(f"{where}: {message}")
