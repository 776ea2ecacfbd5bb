"""The report of `stlkit check`: a versioned JSON document with its provenance, and its tables.

The JSON schema is `stlkit/traffic/schemas/check-1.schema.json` (docs/formats.md explains every field).
Robustness is written at full precision, so a violation by 1e-16 still reads as one; a value of
±infinity (a rule with raw margins and no vehicle to judge) is written as JSON's `Infinity`,
which Python's json and pandas read, and NaN (nothing observed) as null.
"""

from __future__ import annotations

import hashlib
from pathlib import Path
from typing import Any, Iterable, Mapping, Sequence

from stlkit.lang.program import RuleSet

__all__ = ["SCHEMA", "COLUMNS", "sha256", "provenance", "totals", "document", "rows", "results_frame",
           "schema_path"]

SCHEMA = "stlkit-check/1"

#: The columns of `--format csv` and of `results_frame`, one row per recording × ego × rule.
COLUMNS = ("source", "direction", "ego", "rule", "verdict", "satisfied", "robustness", "first_violation_frame",
           "first_violation_s", "worst_frame", "worst_s", "culprit_vehicle", "decided_by")


def sha256(path: str | Path) -> str:
    return hashlib.sha256(Path(path).read_bytes()).hexdigest()


def provenance(rules: RuleSet, rule_names: Sequence[str], params: Mapping[str, float], finite: str,
               plugins: Sequence[str] = ()) -> dict[str, Any]:
    """What a result rests on: the toolkit's version, the rule files and their hashes, the params
    used (SI units, overrides applied), and each checked rule's title and legal reference."""
    from stlkit import __version__
    from stlkit.traffic.monitor import is_scaled

    used = {**rules.registry.default_params(), **rules.param_values(params)}
    return {"stlkit": __version__,
            "rule_files": [{"path": f, "sha256": sha256(f)} for f in rules.files],
            "plugins": list(plugins),
            "params": dict(sorted(used.items())),
            "finite": finite,
            "rules": {name: {"title": rules.rules[name].title, "law": rules.rules[name].law,
                             "robustness": "scaled" if is_scaled(rules.rules[name].body, rules) else "raw"}
                      for name in rule_names}}


def totals(results: Iterable[dict], rule_names: Sequence[str]) -> dict[str, dict]:
    """Per rule: how many egos were checked, satisfied, violated, inconclusive, and the worst value."""
    out = {name: {"checked": 0, "satisfied": 0, "violated": 0, "inconclusive": 0, "worst": None}
           for name in rule_names}
    for r in results:
        t = out[r["rule"]]
        t["checked"] += 1
        t[r["verdict"]] += 1
        if r["robustness"] is not None and (t["worst"] is None or r["robustness"] < t["worst"]):
            t["worst"] = r["robustness"]
    return out


def document(reports: list[dict], prov: dict, rule_names: Sequence[str]) -> dict:
    """The JSON document of one recording (its fields at the top) or of several ("recordings")."""
    for r in reports:
        r["totals"] = totals(r["results"], rule_names)
    head = {"schema": SCHEMA, "provenance": prov}
    if len(reports) == 1:
        return {**head, **reports[0]}
    every = [item for r in reports for item in r["results"]]
    return {**head, "recordings": reports, "totals": totals(every, rule_names)}


def rows(doc: Mapping[str, Any]) -> list[dict]:
    """One row per recording × ego × rule of a report document (COLUMNS)."""
    out = []
    for report in doc.get("recordings", [doc]):
        for r in report["results"]:
            culprit = r.get("culprit") or {}
            row = {"source": report["source"], "direction": r.get("direction"),
                   "culprit_vehicle": culprit.get("vehicle"), "decided_by": culprit.get("decided_by")}
            row.update({c: r.get(c) for c in COLUMNS if c not in row})
            out.append({c: row[c] for c in COLUMNS})
    return out


def results_frame(results) -> "pd.DataFrame":  # noqa: F821
    """A pandas DataFrame of check results: a report document (as `stlkit check --format json`
    prints it, or as `document` builds it) or a list of `stlkit.check` verdicts."""
    import pandas as pd

    if isinstance(results, Mapping):
        return pd.DataFrame(rows(results), columns=list(COLUMNS))
    items = [v.to_json() for v in results]
    return pd.DataFrame(rows({"source": None, "results": items}), columns=list(COLUMNS))


def schema_path() -> Path:
    """The JSON Schema file of the report, shipped with the package."""
    from importlib.resources import files

    return Path(str(files("stlkit.traffic.schemas") / "check-1.schema.json"))
