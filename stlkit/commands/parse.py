"""`stlkit parse FILE`: check a rule file and print it back normalised."""

HELP = "check a rule file (or folder) and print its rules and rule books, normalised"


def add_arguments(p) -> None:
    p.add_argument("path", metavar="FILE", help="a .stl rule file or a folder of them")
    p.add_argument("--core", action="store_true",
                   help="check against the core language only (no traffic predicates, any signal name)")
    p.add_argument("--plugin", action="append", metavar="FILE_OR_MODULE", default=[],
                   help="predicates and signals of a plugin the rules use (repeatable), as for stlkit check")
    p.add_argument("--signal", action="append", metavar="NAME", default=[],
                   help="a column the input will have, which the rules may read as a signal (repeatable)")


def run(args) -> int:
    from stlkit.lang.program import load_rules as load_core
    from stlkit.lang.registry import Registry
    from stlkit.traffic.plugins import load_plugins
    from stlkit.traffic.predicates import REGISTRY
    from stlkit.traffic.rulefiles import load_rules

    if args.core:
        rules = load_core(args.path, load_plugins(args.plugin, Registry(), entry_points=False), args.signal or None)
    else:
        rules = load_rules(args.path, registry=load_plugins(args.plugin, REGISTRY), signals=args.signal)
    print(rules.unparse(), end="")
    return 0
