"""``ipp-opt formulations``: list the named formulations, one line each; ``show`` one as
its resolved TOML table; ``kinds`` lists the part kinds tables may name."""

from __future__ import annotations


def register(subparsers):
    p = subparsers.add_parser(
        "formulations",
        help="list the named formulations; show one as a TOML table",
        description="Without an action: the presets (and formulations plugins registered), "
        "one line each; --all adds the catalogue. 'show NAME' (or 'show FILE.toml') prints "
        "the formulation as its resolved [formulation] table, every key written out, which "
        "--formulation-file reads back. 'kinds' lists the part kinds and their keys. See "
        "docs/formulations.md.",
    )
    p.add_argument(
        "action",
        nargs="?",
        choices=("show", "kinds"),
        help="show: print NAME as a TOML table; kinds: the part kinds and their keys",
    )
    p.add_argument("target", nargs="?", metavar="NAME", help="with show: a name or a .toml file")
    p.add_argument("--all", action="store_true", help="list the catalogue's variants too")
    p.set_defaults(func=run)


def run(args) -> int:
    import formulations

    if args.action is None:
        if args.target is not None:
            raise ValueError(f"unknown action {args.target!r}; use show NAME or kinds")
        shown = formulations.names() if args.all else formulations.registered()
        width = max(len(n) for n in shown)
        for name in shown:
            print(f"{name:<{width}}  {formulations.describe(name)}")
        hidden = len(formulations.names()) - len(shown)
        if hidden:
            print(f"({hidden} more in the catalogue: ipp-opt formulations --all)")
        return 0
    if args.all:
        raise ValueError(f"--all lists names; it does not go with {args.action}")
    if args.action == "kinds":
        if args.target is not None:
            raise ValueError(f"kinds takes no name, got {args.target!r}")
        _kinds()
        return 0
    if args.target is None:
        raise ValueError("show needs a formulation name or a .toml file")
    from ipp_opt import formulation_io

    if args.target.endswith(".toml"):
        f = formulations.from_file(args.target)
        print(formulation_io.dumps(f), end="")
        return 0
    f = formulations.get(args.target)
    print(formulation_io.dumps(f, formulations.describe(args.target)), end="")
    return 0


def _kinds() -> None:
    """One line per kind: its group, its name and its keys."""
    from ipp_opt import formulation_io

    rows = []
    for group, kinds in formulation_io.kinds().items():
        for kind in kinds.values():
            keys = [] if kind.factory else [f.name for f in formulation_io.part_keys(kind.cls)]
            rows.append((group, kind.kind, ", ".join(keys) or "(no keys)"))
        if group in formulation_io.nullable_groups():
            rows.append((group, formulation_io.none_kind(group), "(the part is absent)"))
    wg = max(len(r[0]) for r in rows)
    wk = max(len(r[1]) for r in rows)
    for group, kind, keys in rows:
        print(f"{group:<{wg}}  {kind:<{wk}}  {keys}")
