"""Which rules a monitor judges: a rule set (built-in, a path, or given) and names within it."""

from __future__ import annotations

from pathlib import Path
from typing import Sequence, Union

from stlkit.lang.program import RuleSet
from stlkit.traffic.monitor import default_rule_names
from stlkit.traffic.rulefiles import load_rules

__all__ = ["RulesArg", "choose_rules"]

#: What `rules=` accepts: None (the default rule book's rules), rule names, a RuleSet, or rule files.
RulesArg = Union[None, Sequence[str], RuleSet, str, Path]


def choose_rules(rules: RulesArg = None, rule_set: RuleSet | str | Path | None = None) -> tuple[RuleSet, tuple[str, ...]]:
    """(rule set, names): `rules` as names within `rule_set` (default: the built-in rules), or as the
    rule set itself (a RuleSet or a path to rule files), whose default rules are then judged."""
    if isinstance(rules, RuleSet) or isinstance(rules, (str, Path)) and Path(rules).exists():
        rule_set, rules = rules, None
    if isinstance(rules, str):
        rules = [rules]
    if rule_set is None:
        rule_set = load_rules()
    elif not isinstance(rule_set, RuleSet):
        rule_set = load_rules(rule_set)
    names = tuple(rules) if rules is not None else tuple(default_rule_names(rule_set))
    unknown = [n for n in names if n not in rule_set.rules]
    if unknown:
        raise ValueError(f"unknown rule(s) {unknown}; the rules are {', '.join(rule_set.rules)}")
    return rule_set, names
