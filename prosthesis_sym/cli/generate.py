"""``prosthesis-sym generate``: emit generated/ (see :mod:`prosthesis_sym.codegen.generate`)."""

from __future__ import annotations

__all__ = ["register"]


def register(sub) -> None:
    gen = sub.add_parser("generate", help="generate CasADi functions, C sources and equations into generated/")
    gen.add_argument("--out", metavar="DIR", default=None, help="output folder (default: generated/ of the checkout, or $PROSTHESIS_SYM_GENERATED; "
                          "required for an installed package)")
    gen.add_argument("--force", action="store_true", help="regenerate even if the input hash is unchanged")
    gen.set_defaults(func=run)


def run(args) -> int:
    import os

    from .. import validate
    from ..codegen.generate import generate
    from ..errors import InputError
    from ..runtime.functions import in_checkout

    if args.out is None and not os.environ.get("PROSTHESIS_SYM_GENERATED") and not in_checkout():
        # An installed package's generated/ lies in site-packages: shipped with the wheel, verified
        # by its manifest, and not ours to rewrite. A generation goes where the user says.
        raise InputError("generation needs the project checkout or an output folder: give --out DIR "
                         "(and PROSTHESIS_SYM_GENERATED=DIR to use what it writes)")
    if args.out is not None:
        validate.output_dir("--out", args.out)  # before the minute of derivation, not after
    result = generate(args.out, force=args.force)
    state = "up to date, skipped" if result.skipped else f"wrote {len(result.files)} files"
    print(f"{result.output_dir}: {state} (input hash {result.input_hash[:12]})")
    return 0
