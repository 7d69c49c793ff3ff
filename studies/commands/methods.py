"""``axbycz methods``: the registered initializers with their references."""

from __future__ import annotations

from relax.registry import HELD_STILL, initializers

from ._chain import add_chain_argument, other_chain

NAME = "methods"
HELP = "list the initializers with their references"
ORDER = 20


def add_arguments(p):
    add_chain_argument(p)


def run(args):
    from relax.chain import Chain

    # --chain: the initializers that serve that chain; without it, every one (as before)
    chain = None if args.chain is None else other_chain(args) or Chain.parse(args.chain)
    for name, spec in sorted(initializers().items()):
        if chain is not None and not spec.requirements.serves(chain):
            continue
        need = "".join(
            f" [needs {HELD_STILL[k].split(' (')[0]}]" for k in spec.requirements.held_still
        )
        print(f"{name:8s} {spec.summary}{need}\n         {spec.reference}")
    return 0
