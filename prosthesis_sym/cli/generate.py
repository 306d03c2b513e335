"""``prosthesis-sym generate``: emit generated/ (see :mod:`prosthesis_sym.codegen.generate`)."""

from __future__ import annotations

__all__ = ["register", "StageProgress"]


def register(sub) -> None:
    gen = sub.add_parser("generate", help="generate CasADi functions, C sources and equations into generated/")
    gen.add_argument(
        "--out",
        metavar="DIR",
        default=None,
        help="output folder (default: generated/ of the checkout, or $PROSTHESIS_SYM_GENERATED; "
        "required for an installed package)",
    )
    gen.add_argument("--force", action="store_true", help="regenerate even if the input hash is unchanged")
    gen.add_argument("--progress", action="store_true", help="show the progress bar even when stderr is not a terminal")
    gen.set_defaults(func=run)


class StageProgress:
    """A tqdm bar over the generation's stages on ``stream`` (None: silent), named as each starts.

    It shows the stage, how many are done and the time elapsed, and no ETA:
    the stages differ in cost by two orders of magnitude (the SymPy derivation
    is most of it, and grows as about N^2.5 with the number of segments), so a
    rate per stage would promise a time it cannot know.
    """

    def __init__(self, stages, stream):
        self.stages, self.stream, self.bar = tuple(stages), stream, None

    def __call__(self, stage: str) -> None:
        # The bar starts with the first stage: an up-to-date folder (nothing to do) draws nothing.
        first = self.bar is None
        if first:
            from tqdm import tqdm

            self.bar = tqdm(
                total=len(self.stages),
                file=self.stream,
                disable=self.stream is None,
                desc="generate",
                unit="stage",
                leave=False,
                dynamic_ncols=True,
                bar_format="{desc}: {n}/{total} stages done [{elapsed}]",
            )
        self.bar.set_description_str(f"generate ({stage})", refresh=False)
        if not first:
            self.bar.update(1)  # the previous stage is done
        self.bar.refresh()

    def close(self, finished: bool = True) -> None:
        """Close the bar; ``finished`` fills it (a failed generation leaves it where it stopped)."""
        if self.bar is not None:
            if finished:
                self.bar.set_description_str("generate", refresh=False)
                self.bar.update(self.bar.total - self.bar.n)
                self.bar.refresh()
            self.bar.close()


def run(args) -> int:
    import os

    from .. import validate
    from ..codegen.generate import generate
    from ..errors import InputError
    from ..files import immediate
    from ..runtime.functions import in_checkout
    from . import progress_stream

    if args.out is None and not os.environ.get("PROSTHESIS_SYM_GENERATED") and not in_checkout():
        # An installed package's generated/ lies in site-packages: shipped with the wheel, verified
        # by its manifest, and not ours to rewrite. A generation goes where the user says.
        raise InputError(
            "generation needs the project checkout or an output folder: give --out DIR "
            "(and PROSTHESIS_SYM_GENERATED=DIR to use what it writes)"
        )
    if args.out is not None:
        validate.output_dir("--out", args.out)  # before the minute of derivation, not after
    from ..codegen.generate import GENERATION_STAGES, WRITING_STAGE

    progress = StageProgress((*GENERATION_STAGES, WRITING_STAGE), progress_stream(args.progress))
    try:
        with immediate():  # generate() stages and swaps its folder as one set of its own
            result = generate(args.out, force=args.force, progress=progress)
    except BaseException:
        progress.close(finished=False)
        raise
    progress.close()
    state = "up to date, skipped" if result.skipped else f"wrote {len(result.files)} files"
    print(f"{result.output_dir}: {state} (input hash {result.input_hash[:12]})")
    return 0
