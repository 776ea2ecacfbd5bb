"""`stlkit parse FILE`: check a rule file and print it back normalised."""

HELP = "check a rule file (or folder) and print its rules and rule books, normalised"


def add_arguments(p) -> None:
    p.add_argument("path", metavar="FILE", help="a .stl rule file or a folder of them")
    p.add_argument("--core", action="store_true",
                   help="check against the core language only (no traffic predicates)")


def run(args) -> int:
    from stlkit.lang.registry import Registry
    from stlkit.traffic.rulefiles import load_rules

    rules = load_rules(args.path, registry=Registry() if args.core else None)
    print(rules.unparse(), end="")
    return 0
