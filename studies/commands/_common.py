"""Helpers shared by the subcommands: loading input files, writing outputs safely."""

from __future__ import annotations

from pathlib import Path

from relax.io import load, load_nao
from relax.jsonio import dumps
from relax.units import deg_to_rad, mm_to_m

BUILTIN = {"nao": load_nao}


def add_data_argument(parser):
    parser.add_argument(
        "file",
        metavar="FILE",
        help="measurements (.csv or .npz, see README), or 'nao' for the bundled NAO data",
    )


def add_noise_arguments(parser, help_template):
    """``--noise-B``, ``--noise-A``, ``--noise-C`` (ROT_DEG,TRANS_MM).

    ``help_template`` has a ``{what}`` field.
    """
    for src, what in (("B", "tracker"), ("A", "navigation robot"), ("C", "operation robot")):
        parser.add_argument(
            f"--noise-{src}",
            default=None,
            metavar="ROT_DEG,TRANS_MM",
            help=help_template.format(what=what),
        )


def noise_from_args(args):
    """The NoiseModel of --noise-A/B/C (degrees and millimetres on the command line), or None."""
    from relax.noise import NoiseModel

    pairs = {}
    for src in "ABC":
        text = getattr(args, f"noise_{src}")
        if text is None:
            continue
        try:
            rot, trans = (float(v) for v in text.split(","))
        except ValueError:
            raise ValueError(
                f"Expected `--noise-{src}` as ROT_DEG,TRANS_MM (two numbers), got {text!r}"
            ) from None
        pairs[src] = (deg_to_rad(rot), mm_to_m(trans))
    if not pairs:
        return None
    if "B" not in pairs:
        raise ValueError("Expected `--noise-B` whenever `--noise-A` or `--noise-C` is given")
    return NoiseModel(**pairs)


def load_data(name):
    """A data set from a file path, or a bundled one by name."""
    if name in BUILTIN and not Path(name).exists():
        return BUILTIN[name]()
    return load(name)


def check_writable(path, force=False):
    """Refuse to overwrite a user's file unless ``--force``."""
    path = Path(path)
    if path.exists() and not force:
        raise ValueError(
            f"Refusing to overwrite existing {str(path)!r} (pass --force or choose another path)"
        )
    path.parent.mkdir(parents=True, exist_ok=True)
    return path


def print_json(obj):
    print(dumps(obj, indent=2))
