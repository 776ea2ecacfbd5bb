"""Parsing: the tree it builds, the round trip through `unparse`, and the errors it reports."""

import math

import pytest
from hypothesis import given
from hypothesis import strategies as st

from stlkit.errors import StlError, StlSyntaxError
from stlkit.lang import syntax as s
from stlkit.lang.parser import parse, parse_declarations, parse_formula
from stlkit.testing import formulas

A = s.Compare(s.Signal("a"), ">", s.Num(0.0))
B = s.Compare(s.Signal("b"), ">", s.Num(0.0))


def test_tree_of_a_bounded_always():
    assert parse_formula("G[0, 2](speed < 30)") == s.Always(0.0, 2.0, s.Compare(s.Signal("speed"), "<", s.Num(30.0)))


def test_spans_are_kept_but_not_compared():
    f = parse_formula("  a > 0")
    assert f.span == s.Span(1, 5)
    assert f == A


@pytest.mark.parametrize("text, tree", [
    ("a > 0 & b > 0 | a > 0", s.Or(s.And(A, B), A)),
    ("a > 0 -> b > 0 -> a > 0", s.Implies(A, s.Implies(B, A))),
    ("a > 0 <-> b > 0", s.Iff(A, B)),
    ("!a > 0 & b > 0", s.And(s.Not(A), B)),
    ("G a > 0 & b > 0", s.And(s.Always(0.0, math.inf, A), B)),
    ("a > 0 U[1, 2] b > 0 & a > 0", s.And(s.Until(1.0, 2.0, A, B), A)),
    ("a > 0 U b > 0 U a > 0", s.Until(0.0, math.inf, A, s.Until(0.0, math.inf, B, A))),
    ("a > 0 & forall x: b > 0 | a > 0", s.And(A, s.Forall("x", s.Or(B, A)))),
    ("exists>=3 y: b > 0", s.Exists("y", B, 3)),
    ("P a > 0", s.Previous(A)),
    ("O[0, t_c] a > 0", s.Once(0.0, "t_c", A)),
    ("G[0, inf] a > 0", s.Always(0.0, math.inf, A)),
    ("true U a > 0", s.Until(0.0, math.inf, s.Const(True), A)),
    ("2 * a - -3 > b / 4", s.Compare(s.BinOp("-", s.BinOp("*", s.Num(2.0), s.Signal("a")), s.Num(-3.0)), ">",
                                      s.BinOp("/", s.Signal("b"), s.Num(4.0)))),
    ("-(a + 1) > 0", s.Compare(s.Neg(s.BinOp("+", s.Signal("a"), s.Num(1.0))), ">", s.Num(0.0))),
    ("p(ego, x, 2)", s.Call("p", (s.Var("ego"), s.Var("x"), s.Num(2.0)))),
    ("# a comment\n a > 0 # another", A),
])
def test_precedence_and_associativity(text, tree):
    assert parse_formula(text) == tree


@given(formulas(["a", "b", "speed"], dt=0.1, max_leaves=8))
def test_round_trip(phi):
    assert parse(s.unparse(phi)) == phi


@given(formulas(["a"], dt=0.5, max_leaves=5, predicates=[("p", 1), ("q", 2)], quantifiers=True))
def test_round_trip_with_quantifiers(phi):
    assert parse(s.unparse(phi)) == phi


def test_declarations():
    decls = parse_declarations(
        'param t_c = 3.0 s\n'
        'def slow(x) := fast(x) & a > 0\n'
        'rule R "Title" (StVO §7(2), §7a): G(a > 0)\n'
        'rulebook book: R > {Q, T}\n'
        'include "more.stl"\n')
    assert decls == [
        s.Param("t_c", 3.0, "s"),
        s.Def("slow", ("x",), s.And(s.Call("fast", (s.Var("x"),)), A)),
        s.Rule("R", "Title", "StVO §7(2), §7a", s.Always(0.0, math.inf, A)),
        s.RuleBookDecl("book", (("R",), ("Q", "T"))),
        s.Include("more.stl"),
    ]


@pytest.mark.parametrize("text, line, column, message", [
    ("G[0,3] (speed < 30 && gap > 2)", 1, 21, "unexpected '&'"),
    ("G[0,3] (speed <", 1, 15, "the text ends too early"),
    ("a > 0 $", 1, 7, "unexpected character '$'"),
    ("a >\n\n  > 0", 3, 3, "unexpected '>'"),
    ("forall ego x: a > 0", 1, 12, "unexpected 'x'"),
    ("", 1, 1, "the text ends too early"),
])
def test_syntax_errors_have_position_and_caret(text, line, column, message):
    with pytest.raises(StlSyntaxError) as info:
        parse_formula(text, file="rules/follow.stl")
    err = info.value
    assert (err.line, err.column) == (line, column)
    assert message in err.message
    rendered = str(err)
    assert rendered.startswith(f"rules/follow.stl:{line}:{column}: ")
    if text:
        src, caret = rendered.splitlines()[-2:]
        assert caret == " " * (column - 1) + "^"
        assert src == text.splitlines()[line - 1]


@given(st.text(max_size=40))
def test_any_text_raises_only_stl_errors(text):
    try:
        parse_formula(text)
    except StlError:
        pass


@given(st.text(alphabet="GFOHPXUS!&|-><=()[],: 0123456789.abxyforallexists^\n#", max_size=40))
def test_formula_like_text_raises_only_stl_errors(text):
    try:
        parse_formula(text)
    except StlError:
        pass


@given(st.text(max_size=60))
def test_declarations_raise_only_stl_errors(text):
    try:
        parse_declarations(text)
    except StlError:
        pass


@pytest.mark.parametrize("text, column", [("forall X: X.v > 0", 8), ("exists G: p(G)", 8), ("S > 0", 1)])
def test_operator_letters_are_reserved(text, column):
    with pytest.raises(StlSyntaxError) as info:
        parse_formula(text)
    assert info.value.column == column and "is a reserved word and cannot be a name" in info.value.message


def test_a_param_may_not_take_a_reserved_name():
    with pytest.raises(StlSyntaxError, match="'G' is a reserved word"):
        parse_declarations("param G = 1\n")


def test_a_text_parsed_again_gives_equal_declarations_in_a_list_of_its_own():
    text = "param t = 2 s\nrule R \"a rule\" (a law §1): G(x > t)\n"
    first = parse_declarations(text, file="a.stl")
    first.append("changed by the caller")
    again = parse_declarations(text, file="a.stl")
    assert again == first[:-1] and again is not first
    with pytest.raises(StlSyntaxError) as err:  # a broken text is reported every time, at its place
        parse_declarations("rule R \"a rule\" (a law §1): G(x >)\n", file="b.stl")
    with pytest.raises(StlSyntaxError) as again_err:
        parse_declarations("rule R \"a rule\" (a law §1): G(x >)\n", file="b.stl")
    assert str(err.value) == str(again_err.value) and err.value.file == "b.stl"
