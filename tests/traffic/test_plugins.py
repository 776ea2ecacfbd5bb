"""Plugins: predicates and signals of one's own, from files, modules and entry points, and every
way loading one can fail, each a PluginError that names the plugin."""

import sys
import textwrap
import types
from pathlib import Path

import numpy as np
import pytest

from stlkit.errors import StlError
from stlkit.testing import scenario_of
from stlkit.traffic import plugins
from stlkit.traffic.monitor import check
from stlkit.traffic.plugins import PluginError, load_plugins
from stlkit.traffic.predicates import REGISTRY
from stlkit.traffic.rulefiles import load_rules

EXAMPLES = Path(__file__).resolve().parents[2] / "examples"

TTC_PLUGIN = """\
import numpy as np

import stlkit

REGISTRY = stlkit.Registry()


@REGISTRY.predicate("vehicle", "vehicle", "number")
def ttc_above(ctx, a, b, t):
    gap = (b.x - b.hx) - (a.x + a.hx)
    closing = a.vx - b.vx
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.where(closing > 0, gap / closing, np.inf) - t


@REGISTRY.signal("m/s")
def lateral_speed(ctx, v):
    return np.abs(v.vy)
"""


def write(tmp_path, name, text):
    path = tmp_path / name
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(textwrap.dedent(text))
    return path


def error_of(specs, base=REGISTRY, **kw) -> PluginError:
    with pytest.raises(PluginError) as info:
        load_plugins([str(s) for s in specs], base, entry_points=False, **kw)
    assert isinstance(info.value, StlError)
    return info.value


@pytest.fixture
def ttc_file(tmp_path):
    return write(tmp_path, "ttc.py", TTC_PLUGIN)


@pytest.fixture
def no_entry_points(monkeypatch):
    monkeypatch.setattr(plugins, "entry_points", lambda group: [])


# --------------------------------------------------------------------------- loading


def test_a_plugin_file_adds_its_predicate_and_signal_to_the_built_ins(ttc_file):
    reg = load_plugins([str(ttc_file)], REGISTRY, entry_points=False)
    assert reg.predicates["ttc_above"].kinds == ("vehicle", "vehicle", "number")
    assert reg.signals["lateral_speed"].unit == "m/s"
    assert set(REGISTRY.predicates) < set(reg.predicates) and set(REGISTRY.signals) < set(reg.signals)
    assert reg.closed
    assert "ttc_above" not in REGISTRY.predicates and "lateral_speed" not in REGISTRY.signals  # base untouched


def test_the_loaded_predicate_and_signal_work_in_a_rule(tmp_path, ttc_file):
    reg = load_plugins([str(ttc_file)], REGISTRY, entry_points=False)
    rules = write(tmp_path, "r.stl", """\
        rule T "ttc" (test):
            G(forall x: in_same_lane(ego, x) & in_front_of(ego, x) -> ttc_above(ego, x, 3 s))
        rule L "slow sideways" (test):
            G(lateral_speed < 1)
        """)
    rs = load_rules(rules, registry=reg)
    t = np.arange(3) * 0.5
    # gap 40 - 4.5 - 30 t, closing 10 m/s: TTC 3.55, 3.05, 2.55 s
    sc = scenario_of({1: {"x": 30 * t, "y": 1.75, "vx": 30.0},
                      2: {"x": 40 + 20 * t, "y": 1.75, "vx": 20.0},
                      3: {"x": 100 + 20 * t, "y": 5.25 + 0.25 * t, "vx": 20.0, "vy": 0.5}}, dt=0.5)
    verdicts = {(v.ego, v.rule): v for v in check(sc, rs, explain=True)}
    ttc = verdicts[1, "T"]
    assert not ttc.satisfied and ttc.first_violation_s == 1.0
    assert ttc.culprit["vehicle"] == 2
    assert ttc.culprit["atoms"]["ttc_above(ego, x, 3 s)"] == pytest.approx(2.55 - 3)
    assert verdicts[2, "T"].satisfied  # nobody ahead of vehicle 2 in its lane
    assert verdicts[1, "L"].robustness == pytest.approx(1.0)
    assert verdicts[3, "L"].robustness == pytest.approx(0.5)


def test_a_module_name_is_imported(tmp_path, ttc_file, monkeypatch):
    write(tmp_path, "mypkg/__init__.py", "")
    write(tmp_path, "mypkg/preds.py", TTC_PLUGIN)
    monkeypatch.syspath_prepend(str(tmp_path))
    monkeypatch.delitem(sys.modules, "mypkg", raising=False)
    monkeypatch.delitem(sys.modules, "mypkg.preds", raising=False)
    reg = load_plugins(["mypkg.preds"], REGISTRY, entry_points=False)
    assert "ttc_above" in reg.predicates


def test_several_registries_and_plugins_are_merged(tmp_path, ttc_file):
    other = write(tmp_path, "other.py", """\
        from stlkit import Registry
        from stlkit.traffic.predicates import REGISTRY as BUILT_IN  # imported for its helpers: not a plugin registry

        SIGNALS = Registry()
        PREDICATES = ALIAS = Registry()

        @SIGNALS.signal("m")
        def double_x(ctx, v):
            return 2 * v.x

        @PREDICATES.predicate("vehicle")
        def far(ctx, a):
            return a.x - 100
        """)
    reg = load_plugins([str(ttc_file), str(other)], REGISTRY, entry_points=False)
    assert {"ttc_above", "far"} <= set(reg.predicates) and {"lateral_speed", "double_x"} <= set(reg.signals)


def test_the_same_plugin_named_twice_is_loaded_once(ttc_file):
    reg = load_plugins([str(ttc_file), str(ttc_file.parent / ".." / ttc_file.parent.name / "ttc.py")], REGISTRY,
                       entry_points=False)
    assert "ttc_above" in reg.predicates


def test_a_plugin_may_import_the_modules_beside_it_and_leaves_sys_path_as_it_was(tmp_path):
    write(tmp_path, "helpers_for_plugin.py", "LIMIT = 7.0\n")
    plugin = write(tmp_path, "uses_helper.py", """\
        import stlkit
        from helpers_for_plugin import LIMIT

        REGISTRY = stlkit.Registry()

        @REGISTRY.predicate("vehicle")
        def slower_than_limit(ctx, a):
            return LIMIT - a.vx
        """)
    before = list(sys.path)
    reg = load_plugins([str(plugin)], REGISTRY, entry_points=False)
    assert "slower_than_limit" in reg.predicates
    assert sys.path == before
    sys.modules.pop("helpers_for_plugin", None)


def test_no_plugins_give_a_copy_of_the_base(no_entry_points):
    reg = load_plugins([], REGISTRY)
    assert reg is not REGISTRY and reg.predicates == REGISTRY.predicates and reg.closed


# --------------------------------------------------------------------------- errors, each naming the file


def test_a_missing_file_is_named_with_a_suggestion(tmp_path, ttc_file):
    err = error_of([tmp_path / "tcc.py"])
    assert "tcc.py: plugin file not found; did you mean" in str(err) and "ttc.py" in str(err)


def test_a_path_without_py_suggests_the_file(ttc_file):
    err = error_of([ttc_file.with_suffix("")])
    assert str(ttc_file.with_suffix("")) in str(err) and f"did you mean {str(ttc_file)!r}" in str(err)


def test_a_rule_file_given_as_plugin_points_at_rules_and_the_plugin(tmp_path):
    err = error_of([EXAMPLES / "ttc.stl"])
    assert "ttc.stl" in str(err) and "not a Python file" in str(err)
    assert "--rules" in str(err) and "ttc_plugin.py" in str(err)


def test_a_folder_is_not_a_plugin(tmp_path, ttc_file):
    err = error_of([tmp_path])
    assert str(tmp_path) in str(err) and "is a folder" in str(err) and "ttc.py" in str(err)


def test_an_unknown_module_name_is_neither_file_nor_module(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    write(tmp_path, "my_preds.py", TTC_PLUGIN)
    err = error_of(["my_preds"])
    assert "'my_preds' is neither a .py file nor an importable module" in str(err)
    assert "did you mean the file 'my_preds.py'" in str(err)
    err = error_of(["no_such_pkg_xyz.sub"])
    assert "no_such_pkg_xyz.sub" in str(err)
    err = error_of(["not a module!"])
    assert "'not a module!' is neither a .py file nor an importable module name" in str(err)


def test_a_plugin_that_raises_on_import_names_its_line_and_exception_without_traceback(tmp_path):
    plugin = write(tmp_path, "broken.py", """\
        import stlkit

        REGISTRY = stlkit.Registry()
        LIMITS = {"a": 1}
        LIMIT = LIMITS["b"]
        """)
    err = error_of([plugin])
    text = str(err)
    assert text.startswith(f"{plugin}:5:")
    assert "raised KeyError while it was imported: 'b'" in text
    assert 'LIMIT = LIMITS["b"]' in text  # the source line, not a traceback
    assert "Traceback" not in text and err.line == 5 and isinstance(err.original, KeyError)


def test_an_exception_inside_a_library_is_placed_at_the_plugin_line_that_called_it(tmp_path):
    plugin = write(tmp_path, "bad_unit.py", """\
        import stlkit

        REGISTRY = stlkit.Registry()


        @REGISTRY.signal("kmh")
        def speed_kmh(ctx, v):
            return v.vx * 3.6
        """)
    err = error_of([plugin])
    assert str(err).startswith(f"{plugin}:6:")
    assert "raised RegistryError" in str(err) and "unknown unit 'kmh'" in str(err)
    assert "raised in registry.py" in str(err)


def test_a_syntax_error_in_a_plugin_is_located(tmp_path):
    plugin = write(tmp_path, "typo.py", "import stlkit\nREGISTRY = stlkit.Registry(\n\ndef f(:\n")
    err = error_of([plugin])
    assert str(err).startswith(f"{plugin}:") and "syntax error" in str(err)


def test_a_plugin_that_exits_or_imports_a_missing_package_is_reported(tmp_path):
    err = error_of([write(tmp_path, "exits.py", "import sys\nsys.exit(3)\n")])
    assert "exits.py:2:" in str(err) and "SystemExit" in str(err)
    err = error_of([write(tmp_path, "needs.py", "import no_such_dependency_xyz\n")])
    assert "needs.py:1:" in str(err) and "ModuleNotFoundError" in str(err) and "no_such_dependency_xyz" in str(err)


def test_a_plugin_without_a_registry_says_how_to_make_one(tmp_path):
    plugin = write(tmp_path, "empty.py", "from stlkit import Registry\n\ndef ttc(ctx, a, b):\n    return a.x\n")
    err = error_of([plugin])
    assert str(err).startswith(f"{plugin}: the plugin defines no Registry")
    assert "REGISTRY = stlkit.Registry()" in str(err)


def test_registering_into_the_built_in_registry_is_refused_and_undone(tmp_path):
    plugin = write(tmp_path, "intrusive.py", """\
        from stlkit.traffic.predicates import REGISTRY

        @REGISTRY.predicate("vehicle")
        def sneaky(ctx, a):
            return a.x
        """)
    err = error_of([plugin])
    assert str(plugin) in str(err) and "'sneaky' into the built-in registry" in str(err)
    assert "sneaky" not in REGISTRY.predicates


def test_a_name_registered_by_two_plugins_names_both(tmp_path, ttc_file):
    second = write(tmp_path, "again.py", """\
        import stlkit

        REGISTRY = stlkit.Registry()


        @REGISTRY.predicate("vehicle", "vehicle", "number")
        def ttc_above(ctx, a, b, t):
            return a.x
        """)
    err = error_of([ttc_file, second])
    assert str(err).startswith(f"{second}:6: the plugin registers the predicate 'ttc_above'")
    assert f"already a predicate of plugin {ttc_file}" in str(err)


def test_a_name_clashing_with_a_built_in_says_so(tmp_path):
    plugin = write(tmp_path, "clash.py", """\
        import stlkit

        REGISTRY = stlkit.Registry()

        @REGISTRY.signal("m/s")
        def speed(ctx, v):
            return v.vx
        """)
    err = error_of([plugin])
    assert str(err).startswith(f"{plugin}:5: the plugin registers the signal 'speed', but 'speed' is a built-in signal")


def test_a_predicate_clashing_with_a_built_in_signal_says_so(tmp_path):
    plugin = write(tmp_path, "clash2.py", """\
        import stlkit

        REGISTRY = stlkit.Registry()

        @REGISTRY.predicate("vehicle")
        def lane(ctx, v):
            return v.y
        """)
    err = error_of([plugin])
    assert "registers the predicate 'lane', but 'lane' is a built-in signal" in str(err)


# --------------------------------------------------------------------------- entry points


class FakeEntryPoint:
    def __init__(self, name, value, dist="stlkit-ttc"):
        self.name, self.value, self.group = name, value, plugins.GROUP
        self.module, _, self.attr = value.partition(":")
        self.attr = self.attr or None
        self.dist = types.SimpleNamespace(name=dist)


@pytest.fixture
def installed(tmp_path, monkeypatch):
    """A package `stlkit_ttc_pkg` on the path, with entry points given by the test."""
    write(tmp_path, "stlkit_ttc_pkg/__init__.py", TTC_PLUGIN)
    write(tmp_path, "stlkit_ttc_pkg/broken.py", "import stlkit\nREGISTRY = stlkit.Registry()\n1 / 0\n")
    monkeypatch.syspath_prepend(str(tmp_path))
    for name in ("stlkit_ttc_pkg", "stlkit_ttc_pkg.broken"):
        monkeypatch.delitem(sys.modules, name, raising=False)

    def install(*eps):
        seen = []

        def fake(group):
            seen.append(group)
            return list(eps)

        monkeypatch.setattr(plugins, "entry_points", fake)
        return seen

    return install


def test_an_entry_point_naming_a_registry_is_loaded(installed):
    seen = installed(FakeEntryPoint("ttc", "stlkit_ttc_pkg:REGISTRY"))
    reg = load_plugins([], REGISTRY)
    assert seen == ["stlkit.traffic.predicates"] and "ttc_above" in reg.predicates
    assert "ttc_above" not in load_plugins([], REGISTRY, entry_points=False).predicates


def test_an_entry_point_naming_a_module_is_loaded_and_dedups_with_the_same_plugin(installed):
    installed(FakeEntryPoint("ttc", "stlkit_ttc_pkg"))
    reg = load_plugins(["stlkit_ttc_pkg"], REGISTRY)  # the same module by name and by entry point
    assert "lateral_speed" in reg.signals


def test_entry_point_errors_name_the_entry_point(installed):
    installed(FakeEntryPoint("gone", "stlkit_missing_pkg_xyz:REGISTRY", dist="stlkit-gone"))
    with pytest.raises(PluginError, match=r"entry point 'gone'.*of stlkit-gone.*cannot be imported"):
        load_plugins([], REGISTRY)
    installed(FakeEntryPoint("typo", "stlkit_ttc_pkg:REGISTRYY"))
    with pytest.raises(PluginError, match=r"no attribute 'REGISTRYY'; did you mean 'REGISTRY'"):
        load_plugins([], REGISTRY)
    installed(FakeEntryPoint("fn", "stlkit_ttc_pkg:ttc_above"))
    with pytest.raises(PluginError, match=r"names a function, not a Registry or a module"):
        load_plugins([], REGISTRY)
    installed(FakeEntryPoint("boom", "stlkit_ttc_pkg.broken:REGISTRY"))
    with pytest.raises(PluginError) as info:
        load_plugins([], REGISTRY)
    assert str(info.value).startswith(str(Path(sys.modules["stlkit_ttc_pkg"].__file__).parent / "broken.py") + ":3:")
    assert "entry point 'boom'" in str(info.value) and "ZeroDivisionError" in str(info.value)


def test_an_entry_point_clashing_with_a_plugin_file_names_both(installed, ttc_file):
    installed(FakeEntryPoint("ttc", "stlkit_ttc_pkg:REGISTRY"))
    with pytest.raises(PluginError, match=rf"entry point 'ttc'.*already a predicate of plugin {ttc_file}"):
        load_plugins([str(ttc_file)], REGISTRY)


# --------------------------------------------------------------------------- the worked example


@pytest.fixture(scope="module")
def ttc_example():
    reg = load_plugins([str(EXAMPLES / "ttc_plugin.py")], REGISTRY, entry_points=False)
    return reg, load_rules(EXAMPLES / "ttc.stl", registry=reg)


class View(types.SimpleNamespace):
    pass


def ctx(ttc_max=100.0):
    return types.SimpleNamespace(params={"ttc_max": ttc_max})


def test_example_ttc_is_gap_over_closing_speed_minus_t_min(ttc_example):
    fn = ttc_example[0].predicates["ttc_at_least"].fn
    a = View(x=np.array([0.0, 0.0, 0.0, 0.0, np.nan]), hx=2.0, vx=np.array([30.0, 20.0, 10.0, 30.0, 30.0]))
    b = View(x=np.array([34.0, 34.0, 34.0, 3.0, 34.0]), hx=2.0, vx=20.0)
    out = fn(ctx(), a, b, 3.0)
    # gap 30 m closing 10 m/s; not closing; receding; boxes overlap; ego absent
    np.testing.assert_allclose(out, [0.0, 97.0, 97.0, -3.0, np.nan])
    assert fn(ctx(ttc_max=20.0), a, b, 3.0)[1] == 17.0
    slow = View(x=np.array([0.0]), hx=2.0, vx=np.array([20.0 + 1e-9]))
    assert fn(ctx(), slow, b, 3.0)[0] == 97.0  # continuous as the closing speed falls to 0


def test_example_rule_file_loads_and_checks_a_scene(ttc_example):
    reg, rs = ttc_example
    assert "TTC" in rs.rules and "half_length" in reg.signals
    t = np.arange(3) * 0.5
    sc = scenario_of({1: {"x": 30 * t, "y": 1.75, "vx": 30.0},           # closes in on 2: TTC 3.55 .. 2.55 s
                      2: {"x": 40 + 20 * t, "y": 1.75, "vx": 20.0},
                      3: {"x": 10 + 35 * t, "y": 5.25, "vx": 35.0}}, dt=0.5)  # another lane
    verdicts = {v.ego: v for v in check(sc, rs, explain=True)}
    assert not verdicts[1].satisfied and verdicts[1].first_violation_s == 1.0
    assert verdicts[1].culprit["vehicle"] == 2
    assert verdicts[1].culprit["atoms"]["ttc_at_least(ego, x, 3 s)"] == pytest.approx(-0.45)
    assert verdicts[2].satisfied and verdicts[3].satisfied
