"""``axbycz methods``: the registered initializers with their references."""

from __future__ import annotations

from relax.registry import HELD_STILL, initializers

NAME = "methods"
HELP = "list the initializers with their references"
ORDER = 20


def add_arguments(p):
    pass


def run(args):
    for name, spec in sorted(initializers().items()):
        need = "".join(
            f" [needs {HELD_STILL[k].split(' (')[0]}]" for k in spec.requirements.held_still
        )
        print(f"{name:8s} {spec.summary}{need}\n         {spec.reference}")
    return 0
